"""PrediFlow inference (Algorithm 2) as one object usable without Lightning or Hydra.

``PrediFlow(predictor, refiner)`` turns an observation into many future motions::

    obs human (B, T_o, J, 3), obs robot (B, T_o, K, 3)
      -> C_h = DCT(pad(human)), C_r = DCT(pad(robot))                 (B, L, 3J), (B, L, 3K)
      -> Ŷ_init = predictor.sample(C_h, N)                            (B, N, L, 3J)
      -> Ŷ = refiner.refine(Ŷ_init, C_h, C_r, M, agg)                  (B, S, L, 3J)
      -> IDCT, future frames                                          (B, S, T_p, J, 3)

with S = N for ``agg="mean"`` and N·M for ``agg="all"``. All N·M samples go through the refiner
in one batched forward pass. ``refiner=None`` is the predictor alone.

Deployment (issue #17, ``docs/performance.md``): :meth:`PrediFlow.to_inference` casts the
networks once to bfloat16 and/or compiles them, :meth:`PrediFlow.warm_up` pays the compilation
before the first real frame, and :mod:`prediflow.export` writes a ``torch.export`` file that
runs without prediflow.

Input contract of a trained model (``load_pipeline(path)``; ``examples/deploy.py`` runs it):

- ``human``: (T_o, J, 3) or (B, T_o, J, 3) joint positions, J = :attr:`PrediFlow.n_joints`, in
  the joint order of the training data's skeleton;
- ``robot``: (T_o, K, 3) or (B, T_o, K, 3) robot keypoints (forward kinematics), K =
  :attr:`PrediFlow.n_keypoints`, the same frames as ``human``; only when
  :attr:`PrediFlow.needs_robot`;
- units: metres; frame: the training data's, for the bundled datasets the robot-base frame with
  z up (``docs/data.md``); rate: the training data's frame rate, ``dims["fps"]`` of the model
  file (60 Hz for ``hrc_sim``): T_o frames are T_o / fps seconds of history;
- output: (S, T_p, J, 3) or (B, S, T_p, J, 3) futures, same units and frame, the T_p frames
  after the last observed one.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from prediflow.inputs import (
    Deployment,
    as_count,
    as_tensor,
    check_agg,
    check_count,
    check_finite_output,
    check_poses,
    check_robot_matches,
    flatten_poses,
)
from prediflow.modelfile import load_model_file
from prediflow.models.build import Dims, build_predictor_net, build_refiner_net, robot_conditioned
from prediflow.models.nn.precision import cast_network
from prediflow.models.predictors.base import FrozenPredictor, unwrap
from prediflow.models.refiners.base import InteractionSETransformerNet
from prediflow.ops.dct import observation_dct
from prediflow.streaming import StreamingPredictor

#: The public API (README, examples/deploy.py): the pipeline, its loader, and the deployment
#: helpers that live in :mod:`prediflow.inputs` and :mod:`prediflow.streaming`.
__all__ = ["Deployment", "PrediFlow", "StreamingPredictor", "flatten_poses", "load_pipeline"]

log = logging.getLogger(__name__)


def refiner_robot_cond(refiner: nn.Module | None, robot_cond: bool | None) -> bool:
    """Whether a pipeline with ``refiner`` conditions on the robot: the refiner's ``robot_dim``.

    Raises:
        ValueError: if ``robot_cond`` is given and contradicts how the refiner was built.
    """
    if refiner is None or not hasattr(refiner, "robot_dim"):
        return bool(robot_cond)
    built = refiner.robot_dim is not None
    if robot_cond is not None and bool(robot_cond) != built:
        raise ValueError(
            f"robot_cond={bool(robot_cond)} but the refiner was built with "
            f"robot_dim={refiner.robot_dim}"
        )
    return built


class PrediFlow(nn.Module):
    """Frozen predictor + optional refiner, in the frequency domain.

    Inputs of :meth:`predict`, :meth:`sample_dct`, :meth:`condition` and
    :class:`StreamingPredictor` may be ``torch.Tensor`` or ``numpy.ndarray`` of any float or
    integer dtype on any device: they are converted to the dtype and device of the model's
    parameters (float32 on the CPU unless the model was moved). Anything else (lists, strings,
    bool or complex arrays) is a ``TypeError`` naming the argument.

    Args:
        predictor: a predictor with ``sample(cond (B, L, D), n) -> (B, N, L, D)`` (frozen).
        refiner: a refiner with ``refine(...)`` (docs/CONTRACTS.md) or ``None``.
        t_obs: T_o observed frames.
        t_pred: T_p predicted frames.
        n_dct: L DCT coefficients kept.
        robot_cond: whether the refiner takes the robot observation; ``None``: as the refiner
            was built (its ``robot_dim``, the single record of it), which a given value must
            match.
        deploy: the default ``n``, ``m``, ``agg`` of :meth:`predict` (default 50, 10, mean).
    """

    def __init__(
        self,
        predictor: nn.Module,
        refiner: nn.Module | None,
        t_obs: int,
        t_pred: int,
        n_dct: int,
        robot_cond: bool | None = None,
        deploy: Deployment | None = None,
    ) -> None:
        super().__init__()
        self.deploy = Deployment() if deploy is None else deploy
        self.predictor = predictor
        self.refiner = refiner
        self.t_obs, self.t_pred, self.n_dct = int(t_obs), int(t_pred), int(n_dct)
        self.robot_cond = refiner_robot_cond(refiner, robot_cond)
        window = (self.t_obs, self.t_pred, self.n_dct)
        inner = unwrap(predictor)
        built = tuple(getattr(inner, key, None) for key in ("t_obs", "t_pred", "n_dct"))
        if built != window:
            raise ValueError(
                f"the predictor is built for (t_obs, t_pred, n_dct) = {built}, the pipeline for "
                f"{window}"
            )

    @property
    def dct(self) -> Tensor:
        """(L, T) matrix ``D_L``: the predictor's own (one DCT matrix per model).

        A non-persistent buffer of the predictor, so it follows ``.to(device)`` and ``.double()``
        and is rebuilt from the constructor arguments rather than stored.
        """
        return unwrap(self.predictor).dct

    @property
    def n_frames(self) -> int:
        """T = T_o + T_p."""
        return self.t_obs + self.t_pred

    @property
    def n_joints(self) -> int:
        """J, the human joints per frame that :meth:`predict` expects."""
        return int(self.predictor.dim) // 3

    @property
    def n_keypoints(self) -> int | None:
        """K, the robot keypoints per frame :meth:`predict` expects; ``None`` without the robot."""
        robot_dim = getattr(self.refiner, "robot_dim", None)
        return int(robot_dim) // 3 if self.needs_robot and robot_dim is not None else None

    @property
    def needs_robot(self) -> bool:
        """Whether inference uses the robot observation (``robot_cond`` and a refiner)."""
        return self.robot_cond and self.refiner is not None

    def _reference(self) -> Tensor:
        """A tensor with the dtype and device inputs are converted to.

        The DCT buffer: it follows ``.to(device)`` and ``.double()`` like the parameters but
        stays float32 when :meth:`to_inference` casts only the networks to bfloat16.
        """
        return self.dct

    def networks(self) -> dict[str, nn.Module | None]:
        """The heavy networks :meth:`to_inference` casts and compiles, by part.

        ``predictor``: the predictor's ``net`` (SwiftDiff's MLP, the TransFusion/HumanMAC
        denoisers; ``None`` for DLow). ``refiner``: the interaction-aware SE-Transformer of the
        flow, MeanFlow and deterministic refiners (``None`` for the GCN refiner or none).
        """
        inner = unwrap(self.predictor)
        pred_net = getattr(inner, "net", None)
        ref_net = getattr(self.refiner, "net", None)
        return {
            "predictor": pred_net if isinstance(pred_net, nn.Module) else None,
            "refiner": ref_net if isinstance(ref_net, InteractionSETransformerNet) else None,
        }

    def to_inference(
        self,
        dtype: torch.dtype | None = None,
        compile: bool = False,
        parts: tuple[str, ...] = ("predictor", "refiner"),
    ) -> PrediFlow:
        """Prepare the pipeline for deployment, in place: eval mode, no gradients, casts, compile.

        ``dtype`` casts the weights of :meth:`networks` once (native bfloat16 matmuls instead of
        autocast re-casting them on every call); their inputs are cast on the way in and their
        outputs back to float32, so the DCT, the diffusion formulas, the solver steps and alpha
        stay float32, as do the parts :meth:`networks` lists as ``None``. The measured parity
        bound is in ``docs/performance.md``. ``compile`` wraps the predictor's network and the
        refiner's SE-Transformer stack in ``torch.compile`` (compiled on the first call for each
        input shape: call :meth:`warm_up` with the deployment's N and M first). A model made
        with this method is for inference: keep training and saving on an untouched copy.

        Args:
            dtype: ``None`` or ``torch.float32`` (no cast), or ``torch.bfloat16`` /
                ``torch.float16``.
            compile: whether to ``torch.compile`` the networks.
            parts: the networks ``dtype`` applies to. ``("refiner",)`` keeps SwiftDiff in
                float32: its one-step formula divides by sqrt(alpha_hat*) = 0.028 and so
                amplifies the rounding of its input noise 36-fold, most of the bfloat16
                difference (docs/performance.md).

        Returns:
            ``self``.
        """
        if dtype is not None and not dtype.is_floating_point:
            raise ValueError(f"dtype must be a floating-point dtype, got {dtype}")
        if bad := set(parts) - {"predictor", "refiner"}:
            raise ValueError(f"parts must name 'predictor' and/or 'refiner', got {sorted(bad)}")
        self.eval()
        self.requires_grad_(False)
        nets = self.networks()
        if dtype is not None and dtype != self.dct.dtype:
            pred_net, ref_net = nets["predictor"], nets["refiner"]
            cast_pred = pred_net is not None and "predictor" in parts
            if cast_pred and next(pred_net.parameters()).dtype != dtype:
                cast_network(pred_net, dtype, self.dct.dtype)
            if ref_net is not None and "refiner" in parts:
                ref_net.to(dtype)  # casts its own inputs and outputs
            kept = [part for part, net in nets.items() if net is None or part not in parts]
            if kept:
                log.info("to_inference: %s stay in %s", " and ".join(kept), self.dct.dtype)
        if compile:
            if nets["predictor"] is not None:
                nets["predictor"].compile()
            if nets["refiner"] is not None:
                nets["refiner"].transformer.compile()
        return self

    def warm_up(
        self,
        n: int | None = None,
        m: int | None = None,
        agg: str | None = None,
        batch: int = 1,
        calls: int = 2,
    ) -> list[float]:
        """Run ``calls`` predictions on a held pose to compile and warm the caches first.

        Args:
            n, m, agg: the deployment's sampling settings (compiled graphs are per shape);
                ``None``: :attr:`deploy`'s.
            batch: B, the deployment's observations per call.
            calls: how many calls (>= 1).

        Returns:
            The wall time of each call in seconds (the first includes any compilation).
        """
        human = torch.zeros(batch, self.t_obs, self.n_joints, 3)
        robot = torch.zeros(batch, self.t_obs, self.n_keypoints or 1, 3)
        times = []
        for _ in range(max(1, int(calls))):
            start = time.perf_counter()
            self.predict(human, robot if self.needs_robot else None, n=n, m=m, agg=agg)
            times.append(time.perf_counter() - start)
        return times

    def as_input(self, x: Any, name: str = "observation") -> Tensor:
        """Convert an array to a tensor of the model's parameter dtype and device.

        Args:
            x: ``torch.Tensor`` or ``numpy.ndarray`` of any float/integer dtype, any shape.
            name: the argument's name for error messages.

        Returns:
            A tensor of the same shape on the model's device, in its parameter dtype.

        Raises:
            TypeError: for non-array inputs or bool/complex dtypes.
            ValueError: for NaN/inf or values that do not fit the model's dtype.
        """
        return as_tensor(x, name, self._reference())

    def encode(self, x_flat: Tensor) -> Tensor:
        """(..., T, D) -> (..., L, D) with the module's DCT matrix."""
        return torch.matmul(self.dct.to(x_flat.dtype), x_flat)

    def decode_future(self, y: Tensor, n_joints: int) -> Tensor:
        """(..., L, 3J) coefficients -> (..., T_p, J, 3) future poses."""
        x = torch.matmul(self.dct.to(y.dtype).transpose(0, 1), y)  # (..., T, 3J)
        return x[..., self.t_obs :, :].reshape(*x.shape[:-2], self.t_pred, n_joints, 3)

    def condition(self, obs: Tensor | np.ndarray, name: str = "observation") -> Tensor:
        """DCT of the LastFrame-padded observation: (B, T_o', J, 3) -> (B, L, 3J).

        ``T_o' >= T_o`` frames are accepted and only the MOST RECENT T_o frames
        (``obs[:, -T_o:]``) are used, so a history buffer can be passed as is. Full windows
        (observation + future) must be sliced to ``[:, :T_o]`` by the caller.

        Args:
            obs: (B, T_o', J, 3) observation, tensor or numpy, any float/integer dtype.
            name: the argument's name for error messages.

        Returns:
            (B, L, 3J) condition in the model's dtype, on its device.

        Raises:
            TypeError: for a non-array or a bool/complex ``obs``.
            ValueError: for a bad shape, B = 0, zero joints, fewer than T_o frames, NaN/inf,
                or a DCT that overflows (input out of range).
        """
        obs = self.as_input(obs, name)
        check_poses(obs, name, self.t_obs)
        flat = flatten_poses(obs[:, -self.t_obs :])  # (B, T_o, 3J)
        cond = observation_dct(flat, self.dct)  # (B, L, 3J)
        check_finite_output(cond, f"the DCT of {name}", obs)
        return cond

    def conditions(
        self, human: Tensor | np.ndarray, robot: Tensor | np.ndarray | None
    ) -> tuple[Tensor, Tensor | None]:
        """C_h (B, L, 3J) and, if :attr:`needs_robot`, C_r (B, L, 3K).

        Args:
            human: (B, T_o', J, 3) human observation (the most recent T_o frames are used).
            robot: (B, T_o', K, 3) robot observation with the same B and T_o' as ``human``;
                ignored (may be ``None``) when the model does not use the robot.

        Raises:
            ValueError: if a needed robot stream is missing or does not match ``human``.
        """
        human = self.as_input(human, "human")
        check_poses(human, "human", self.t_obs)
        check_count(human.shape[2], self.n_joints, "human", "joints", self.t_obs)
        cond_h = self.condition(human, "human")
        if not self.needs_robot:
            return cond_h, None
        if robot is None:
            raise ValueError("robot_cond=true but no robot observation was given")
        robot = self.as_input(robot, "robot")
        check_robot_matches(human, robot)
        check_poses(robot, "robot", self.t_obs)
        if self.n_keypoints is not None:
            check_count(robot.shape[2], self.n_keypoints, "robot", "keypoints", self.t_obs)
        cond_r = self.condition(robot, "robot")
        return cond_h, cond_r

    @torch.inference_mode()
    def sample_dct(
        self,
        human: Tensor | np.ndarray,
        robot: Tensor | np.ndarray | None,
        n: int,
        m: int = 1,
        agg: str = "mean",
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Coarse and refined DCT samples.

        Args:
            human: (B, T_o', J, 3) human observation, T_o' >= T_o; the most recent T_o frames
                are used. Tensor or numpy, any float/integer dtype.
            robot: (B, T_o', K, 3) robot observation (same B, T_o') if :attr:`needs_robot`,
                else ignored.
            n: N coarse predictions (integer >= 1).
            m: M residuals per coarse prediction (integer >= 1).
            agg: ``"mean"`` or ``"all"``.
            generator: optional RNG.

        Returns:
            ``(y_init (B, N, L, D), y (B, S, L, D))``; ``y`` is ``y_init`` without a refiner.

        Raises:
            TypeError: for non-array inputs.
            ValueError: for bad counts, ``agg``, shapes or values, and non-finite outputs.
        """
        n, m, agg = as_count(n, "n"), as_count(m, "m"), check_agg(agg)
        human = self.as_input(human, "human")
        cond_h, cond_r = self.conditions(human, robot)
        y_init = self.predictor.sample(cond_h, n, generator=generator)  # (B, N, L, D)
        check_finite_output(y_init, "the predictor's output", human)
        if self.refiner is None:
            return y_init, y_init
        y = self.refiner.refine(y_init, cond_h, cond_r, m=m, agg=agg, generator=generator)
        check_finite_output(y, "the refiner's output", human)
        return y_init, y

    @torch.inference_mode()
    def predict(
        self,
        human: Tensor | np.ndarray,
        robot: Tensor | np.ndarray | None = None,
        n: int | None = None,
        m: int | None = None,
        agg: str | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Future human motion samples.

        Inputs may be tensors or numpy arrays of any float or integer dtype; they are converted
        to the model's parameter dtype and device. An observation longer than T_o frames is a
        history: only its MOST RECENT T_o frames (``human[..., -T_o:, :, :]``) are used.

        Args:
            human: (B, T_o', J, 3) or (T_o', J, 3) observed human poses (metres), T_o' >= T_o.
            robot: (B, T_o', K, 3) or (T_o', K, 3) observed robot keypoints, same B and T_o'
                as ``human``; needed iff :attr:`needs_robot`, otherwise ignored.
            n: N coarse predictions (integer >= 1, not bool); ``None``: :attr:`deploy`'s
                (the model file's ``deploy.n``, 50 unless its preset chose another).
            m: M residuals each (integer >= 1, not bool); ``None``: :attr:`deploy`'s.
            agg: ``"mean"`` (S = N) or ``"all"`` (S = N·M for a stochastic refiner);
                ``None``: :attr:`deploy`'s.
            generator: optional RNG on the model's device.

        Returns:
            (B, S, T_p, J, 3) finite tensor, or (S, T_p, J, 3) for an unbatched observation.

        Raises:
            TypeError: if ``human``/``robot`` is not a real-valued tensor or numpy array.
            ValueError: for bad shapes (B = 0, no joints, < T_o frames, robot not matching
                human), NaN/inf inputs, bad ``n``/``m``/``agg``, or a non-finite output.
        """
        n, m, agg = self.deploy.resolve(n, m, agg)
        human = self.as_input(human, "human")
        single = human.dim() == 3
        if not self.needs_robot:
            robot = None
        elif robot is not None:
            robot = self.as_input(robot, "robot")
            if single and robot.dim() != 3:
                raise ValueError(
                    f"human is unbatched {tuple(human.shape)}, so robot must be (T, K, 3), "
                    f"got {tuple(robot.shape)}"
                )
        if single:
            human = human[None]
            robot = None if robot is None else robot[None]
        _, y = self.sample_dct(human, robot, n, m, agg, generator)
        out = self.decode_future(y, human.shape[2])  # (B, S, T_p, J, 3)
        check_finite_output(out, "the predicted motion", human)
        return out[0] if single else out

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, map_location: str | torch.device = "cpu"
    ) -> PrediFlow:
        """Rebuild a trained pipeline from a model file (same as :func:`load_pipeline`)."""
        return load_pipeline(path, map_location=map_location)


def load_pipeline(path: str | Path, map_location: str | torch.device = "cpu") -> PrediFlow:
    """Load a model file (``<run>/checkpoints/prediflow.pt``) as a :class:`PrediFlow` in eval mode.

    The file is read with ``torch.load(weights_only=True)`` (:mod:`prediflow.modelfile`) and the
    networks are rebuilt from the fixed registry (:mod:`prediflow.models.build`).

    Args:
        path: the model file.
        map_location: device of the returned model (``"cpu"``, ``"cuda"``).

    Raises:
        ValueError: if ``path`` is not a readable prediflow model file.
    """
    blob = load_model_file(path, map_location)
    cfg, dims = blob["config"], Dims.of(blob["dims"])
    predictor = build_predictor_net(cfg["predictor"], dims)
    predictor.load_state_dict(blob["predictor"])
    refiner = None
    if blob.get("refiner") is not None:
        refiner = build_refiner_net(cfg["refiner"], dims, robot_conditioned(cfg))
        refiner.load_state_dict(blob["refiner"])
    try:
        deploy = Deployment.from_config(cfg.get("deploy"))
    except ValueError as err:
        raise ValueError(f"checkpoint {path} is not a valid prediflow model file: {err}") from err
    model = PrediFlow(
        FrozenPredictor(predictor),
        refiner,
        dims.t_obs,
        dims.t_pred,
        dims.n_dct,
        deploy=deploy,
    )
    return model.to(map_location).eval()
