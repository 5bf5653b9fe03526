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
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from prediflow.models.nn.precision import cast_network
from prediflow.ops.dct import dct_matrix
from prediflow.ops.padding import pad_last_frame

AGGREGATIONS = ("mean", "all")

log = logging.getLogger(__name__)


def flatten_poses(x: Tensor) -> Tensor:
    """(..., T, J, 3) -> (..., T, 3J), joint-major."""
    if x.dim() < 3 or x.shape[-1] != 3:
        raise ValueError(f"expected poses (..., T, J, 3), got shape {tuple(x.shape)}")
    return x.reshape(*x.shape[:-2], x.shape[-2] * 3)


# --------------------------------------------------------------------------- input checks
def _is_real_dtype(dtype: torch.dtype) -> bool:
    """Whether a torch dtype is a float or integer dtype (not bool, not complex)."""
    return dtype != torch.bool and not dtype.is_complex


def _all_finite(x: Tensor) -> bool:
    """Whether every element of ``x`` is finite (integer tensors always are)."""
    return not x.is_floating_point() or bool(torch.isfinite(x).all())


def _as_tensor(x: Any, name: str, like: Tensor) -> Tensor:
    """Convert a real-valued array to a tensor with ``like``'s dtype and device.

    Args:
        x: a ``torch.Tensor`` or ``numpy.ndarray`` of any float or integer dtype, any shape.
        name: the argument's name, for error messages (``"human"``, ``"robot"``).
        like: a tensor with the target dtype and device (the model's parameters).

    Returns:
        ``x`` as a tensor of ``like.dtype`` on ``like.device``, same shape (no copy if it
        already is one).

    Raises:
        TypeError: for anything but a real-valued tensor/array (lists, strings, bool, complex).
        ValueError: if ``x`` contains NaN/inf, or values beyond the range of ``like.dtype``.
    """
    if isinstance(x, np.ndarray):
        if x.dtype.kind not in "iuf":
            raise TypeError(
                f"{name} must be a float or integer array, got a numpy array of dtype {x.dtype}"
            )
        src = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float64))
    elif isinstance(x, Tensor):
        if not _is_real_dtype(x.dtype):
            raise TypeError(f"{name} must be a float or integer tensor, got dtype {x.dtype}")
        src = x
    else:
        raise TypeError(
            f"{name} must be a torch.Tensor or numpy.ndarray of poses, got {type(x).__name__}"
        )
    if not _all_finite(src):
        raise ValueError(f"{name} contains NaN or inf")
    out = src.to(device=like.device, dtype=like.dtype)
    if not _all_finite(out):
        biggest = src.abs().max().item()
        raise ValueError(
            f"{name} has values beyond the range of {like.dtype} (max |x| = {biggest:.3g}); "
            "poses are expected in metres"
        )
    return out


def _as_count(value: Any, name: str) -> int:
    """Validate a sample count (N or M): a Python or numpy integer >= 1, never a bool.

    Raises:
        ValueError: for bools, floats (even 3.0), strings, other types and values < 1.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(
            f"{name} must be an integer >= 1, got {value!r} of type {type(value).__name__}"
        )
    if value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {int(value)}")
    return int(value)


def _check_agg(agg: Any) -> str:
    """Validate the aggregation mode: ``"mean"`` or ``"all"``."""
    if not isinstance(agg, str) or agg not in AGGREGATIONS:
        raise ValueError(f'agg must be "mean" or "all", got {agg!r}')
    return agg


@dataclass(frozen=True)
class Deployment:
    """The sampling settings a model is deployed with: what :meth:`PrediFlow.predict` and
    :class:`StreamingPredictor` use when no ``n``/``m``/``agg`` is given.

    A model file records them (its config's ``deploy`` entry: ``conf/train.yaml``), so a
    preset such as ``experiment=realtime_cpu`` ships the N x M that meets its latency budget.

    Args:
        n: N coarse predictions (integer >= 1).
        m: M residuals per coarse prediction (integer >= 1).
        agg: ``"mean"`` or ``"all"``.

    Raises:
        ValueError: for a bad count or aggregation mode.
    """

    n: int = 50
    m: int = 10
    agg: str = "mean"

    def __post_init__(self) -> None:
        _as_count(self.n, "deploy.n")
        _as_count(self.m, "deploy.m")
        _check_agg(self.agg)

    @classmethod
    def from_config(cls, entry: Any) -> Deployment:
        """``Deployment`` from a config's ``deploy`` mapping; ``None`` (older model files):
        the defaults (50, 10, mean). Missing keys take their defaults.

        Raises:
            ValueError: if ``entry`` is not a mapping, holds unknown keys or bad values.
        """
        if entry is None:
            return cls()
        if not isinstance(entry, dict):
            raise ValueError(f"deploy must be a mapping of n, m, agg, got {entry!r}")
        unknown = set(entry) - {"n", "m", "agg"}
        if unknown:
            raise ValueError(f"deploy has unknown keys {sorted(unknown)}; allowed: n, m, agg")
        return cls(**entry)

    def resolve(self, n: Any, m: Any, agg: Any) -> tuple[int, int, str]:
        """Each of ``n``, ``m``, ``agg`` validated, or this deployment's value where ``None``."""
        return (
            _as_count(self.n if n is None else n, "n"),
            _as_count(self.m if m is None else m, "m"),
            _check_agg(self.agg if agg is None else agg),
        )


def _check_poses(obs: Tensor, name: str, t_obs: int) -> None:
    """Validate a (B, T, P, 3) observation with B >= 1, P >= 1 and T >= T_o.

    Raises:
        ValueError: naming ``name`` and the offending shape.
    """
    if obs.dim() != 4 or obs.shape[-1] != 3:
        raise ValueError(f"{name} must be (B, T_o, J, 3), got {tuple(obs.shape)}")
    if obs.shape[0] == 0:
        raise ValueError(f"{name} is an empty batch (B = 0), got {tuple(obs.shape)}")
    if obs.shape[2] == 0:
        raise ValueError(f"{name} has zero joints/keypoints, got {tuple(obs.shape)}")
    if obs.shape[1] < t_obs:
        raise ValueError(f"{name} has {obs.shape[1]} frames, need T_o={t_obs}")


def _check_robot_matches(human: Tensor, robot: Tensor) -> None:
    """The robot observation (B, T, K, 3) must cover the same B windows and T frames as human.

    Raises:
        ValueError: for a robot of another rank, last dim, batch size or frame count.
    """
    if robot.dim() != 4 or robot.shape[-1] != 3:
        raise ValueError(
            f"robot must be (B, T, K, 3) like human {tuple(human.shape)}, got {tuple(robot.shape)}"
        )
    if robot.shape[0] != human.shape[0]:
        raise ValueError(f"robot has batch size {robot.shape[0]} but human has {human.shape[0]}")
    if robot.shape[1] != human.shape[1]:
        raise ValueError(
            f"robot has {robot.shape[1]} frames but human has {human.shape[1]}: "
            "both streams must cover the same frames"
        )


def _check_count(got: int, want: int, name: str, what: str, t_obs: int) -> None:
    """Refuse a joint (or keypoint) count other than the model's, in those terms.

    Raises:
        ValueError: e.g. ``human has 20 joints, the model expects 24 (human: (B, T_o=30, 24, 3)
            in metres)``.
    """
    if got != want:
        raise ValueError(
            f"{name} has {got} {what}, the model expects {want} "
            f"({name}: (B, T_o={t_obs}, {want}, 3) or (T_o, {want}, 3), in metres)"
        )


def _check_finite_output(x: Tensor, what: str, human: Tensor) -> None:
    """Raise if a computed tensor overflowed although the (finite) input did not.

    Args:
        x: the computed tensor (DCT coefficients or poses).
        what: what ``x`` is, for the message.
        human: the (finite) input, to report its largest magnitude.
    """
    if not _all_finite(x):
        biggest = human.abs().max().item() if human.numel() else 0.0
        raise ValueError(
            f"{what} is not finite (NaN or inf) although the input is: the input is probably "
            f"out of range (positions are expected in metres; largest |value| = {biggest:.3g})"
        )


class PrediFlow(nn.Module):
    """Frozen predictor + optional refiner, in the frequency domain.

    Inputs of :meth:`predict`, :meth:`sample_dct`, :meth:`condition` and
    :class:`StreamingPredictor` may be ``torch.Tensor`` or ``numpy.ndarray`` of any float or
    integer dtype on any device: they are converted to the dtype and device of the model's
    parameters (float32 on the CPU unless the model was moved). Anything else (lists, strings,
    bool or complex arrays) is a ``TypeError`` naming the argument.

    Args:
        predictor: a predictor with ``sample(cond (B, L, D), n) -> (B, N, L, D)`` (frozen).
        refiner: a refiner with ``refine(...)`` (CONTRACTS.md) or ``None``.
        t_obs: T_o observed frames.
        t_pred: T_p predicted frames.
        n_coeffs: L DCT coefficients kept.
        robot_cond: whether the refiner takes the robot observation.
        deploy: the default ``n``, ``m``, ``agg`` of :meth:`predict` (default 50, 10, mean).
    """

    def __init__(
        self,
        predictor: nn.Module,
        refiner: nn.Module | None,
        t_obs: int,
        t_pred: int,
        n_coeffs: int,
        robot_cond: bool,
        deploy: Deployment | None = None,
    ) -> None:
        super().__init__()
        self.deploy = Deployment() if deploy is None else deploy
        self.predictor = predictor
        self.refiner = refiner
        self.t_obs, self.t_pred, self.n_coeffs = int(t_obs), int(t_pred), int(n_coeffs)
        self.robot_cond = bool(robot_cond)
        total = self.t_obs + self.t_pred
        self.register_buffer("dct", dct_matrix(total, n_coeffs), persistent=False)  # (L, T)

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
        from prediflow.models.refiners.base import InteractionSETransformerNet

        inner = getattr(self.predictor, "predictor", self.predictor)  # FrozenPredictor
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
        return _as_tensor(x, name, self._reference())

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
        _check_poses(obs, name, self.t_obs)
        flat = flatten_poses(obs[:, -self.t_obs :])  # (B, T_o, 3J)
        cond = self.encode(pad_last_frame(flat, self.n_frames))  # (B, L, 3J)
        _check_finite_output(cond, f"the DCT of {name}", obs)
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
        _check_poses(human, "human", self.t_obs)
        _check_count(human.shape[2], self.n_joints, "human", "joints", self.t_obs)
        cond_h = self.condition(human, "human")
        if not self.needs_robot:
            return cond_h, None
        if robot is None:
            raise ValueError("robot_cond=true but no robot observation was given")
        robot = self.as_input(robot, "robot")
        _check_robot_matches(human, robot)
        _check_poses(robot, "robot", self.t_obs)
        if self.n_keypoints is not None:
            _check_count(robot.shape[2], self.n_keypoints, "robot", "keypoints", self.t_obs)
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
        n, m, agg = _as_count(n, "n"), _as_count(m, "m"), _check_agg(agg)
        human = self.as_input(human, "human")
        cond_h, cond_r = self.conditions(human, robot)
        y_init = self.predictor.sample(cond_h, n, generator=generator)  # (B, N, L, D)
        _check_finite_output(y_init, "the predictor's output", human)
        if self.refiner is None:
            return y_init, y_init
        y = self.refiner.refine(y_init, cond_h, cond_r, m=m, agg=agg, generator=generator)
        _check_finite_output(y, "the refiner's output", human)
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
        _check_finite_output(out, "the predicted motion", human)
        return out[0] if single else out

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, map_location: str | torch.device = "cpu"
    ) -> PrediFlow:
        """Rebuild a trained pipeline from a model file (same as :func:`load_pipeline`)."""
        return load_pipeline(path, map_location=map_location)


def load_pipeline(path: str | Path, map_location: str | torch.device = "cpu") -> PrediFlow:
    """Load a model file (``<run>/checkpoints/prediflow.pt``) as a :class:`PrediFlow` in eval mode.

    The file is read with ``torch.load(weights_only=True)`` and the networks are rebuilt from
    the fixed registry; see :mod:`prediflow.lit.checkpoints`.

    Args:
        path: the model file.
        map_location: device of the returned model (``"cpu"``, ``"cuda"``).

    Raises:
        ValueError: if ``path`` is not a readable prediflow model file.
    """
    from prediflow.lit.checkpoints import load_pipeline as load

    return load(path, map_location=map_location)


def _check_frame(frame: Tensor, name: str, buffered: deque[Tensor]) -> None:
    """A streamed frame must be (P, 3), P >= 1, with the same P as the frames buffered."""
    if frame.dim() != 2 or frame.shape[-1] != 3 or frame.shape[0] == 0:
        raise ValueError(f"a {name} frame must be (P, 3) with P >= 1, got {tuple(frame.shape)}")
    if buffered and buffered[-1].shape != frame.shape:
        raise ValueError(
            f"a {name} frame of shape {tuple(frame.shape)} follows frames of shape "
            f"{tuple(buffered[-1].shape)}; call reset() to start a new stream"
        )


class StreamingPredictor:
    """Feed frames one at a time (e.g. at 60 Hz); predict once T_o aligned frames are buffered.

    The human and robot buffers always hold the same frames (the last T_o pushed ones).

    Gap policy: if the model uses the robot (:attr:`PrediFlow.needs_robot`) and a frame
    arrives without a robot frame, the frame cannot be aligned, so BOTH buffers are cleared,
    the frame is dropped and :attr:`n_gaps` is incremented; predictions resume once T_o new
    aligned frames have arrived. For a model without robot conditioning the robot argument is
    ignored. An invalid frame (wrong type, shape, joint count, NaN/inf) raises
    ``TypeError``/``ValueError`` and leaves the buffers untouched.

    Args:
        model: a :class:`PrediFlow`.
        n, m, agg: sampling settings passed to :meth:`PrediFlow.predict` (validated here);
            ``None``: the model's :attr:`PrediFlow.deploy` values (its model file's preset).

    Raises:
        ValueError: for bad ``n``, ``m`` or ``agg``.
    """

    def __init__(
        self,
        model: PrediFlow,
        n: int | None = None,
        m: int | None = None,
        agg: str | None = None,
    ) -> None:
        self.model = model
        self.n, self.m, self.agg = model.deploy.resolve(n, m, agg)
        self.n_gaps = 0
        self._human: deque[Tensor] = deque(maxlen=model.t_obs)
        self._robot: deque[Tensor] = deque(maxlen=model.t_obs)

    @property
    def ready(self) -> bool:
        """Whether T_o (aligned) frames have been received since the start or the last reset."""
        return len(self._human) == self.model.t_obs

    def reset(self) -> None:
        """Forget all buffered frames (e.g. at the start of a new stream)."""
        self._human.clear()
        self._robot.clear()

    def push(
        self,
        human: Tensor | np.ndarray,
        robot: Tensor | np.ndarray | None = None,
        predict: bool = True,
    ) -> Tensor | None:
        """Add one frame; return predictions once T_o aligned frames are buffered.

        Args:
            human: (J, 3) human poses of this frame (tensor or numpy, any float/int dtype).
            robot: (K, 3) robot keypoints of the same frame; ``None`` is a gap if the model
                uses the robot (see the class docstring), ignored otherwise.
            predict: ``False`` only buffers the frame. To fit a frame budget that one
                prediction exceeds, predict on every k-th frame and buffer the others.

        Returns:
            (S, T_p, J, 3) predicted futures, or ``None`` until T_o aligned frames arrived
            (and always with ``predict=False``).

        Raises:
            TypeError, ValueError: for an invalid frame (the buffers are not modified).
        """
        h = self.model.as_input(human, "human")
        _check_frame(h, "human", self._human)
        if h.shape[0] != self.model.n_joints:
            raise ValueError(
                f"a human frame has {h.shape[0]} joints, the model expects {self.model.n_joints}"
            )
        r: Tensor | None = None
        if self.model.needs_robot:
            if robot is None:
                self.reset()
                self.n_gaps += 1
                return None
            r = self.model.as_input(robot, "robot")
            _check_frame(r, "robot", self._robot)
            want = self.model.n_keypoints
            if want is not None and r.shape[0] != want:
                raise ValueError(
                    f"a robot frame has {r.shape[0]} keypoints, the model expects {want}"
                )
        self._human.append(h)
        if r is not None:
            self._robot.append(r)
        if not self.ready or not predict:
            return None
        robot_obs = torch.stack(list(self._robot)) if r is not None else None  # (T_o, K, 3)
        return self.model.predict(
            torch.stack(list(self._human)), robot_obs, n=self.n, m=self.m, agg=self.agg
        )


def describe(model: PrediFlow) -> dict[str, Any]:
    """Parameter counts of the pipeline's parts."""
    count = lambda mod: 0 if mod is None else sum(p.numel() for p in mod.parameters())  # noqa: E731
    return {"predictor_params": count(model.predictor), "refiner_params": count(model.refiner)}
