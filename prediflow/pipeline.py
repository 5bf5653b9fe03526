"""PrediFlow inference (Algorithm 2) as one object usable without Lightning or Hydra.

``PrediFlow(predictor, refiner)`` turns an observation into many future motions::

    obs human (B, T_o, J, 3), obs robot (B, T_o, K, 3)
      -> C_h = DCT(pad(human)), C_r = DCT(pad(robot))                 (B, L, 3J), (B, L, 3K)
      -> Ŷ_init = predictor.sample(C_h, N)                            (B, N, L, 3J)
      -> Ŷ = refiner.refine(Ŷ_init, C_h, C_r, M, agg)                  (B, S, L, 3J)
      -> IDCT, future frames                                          (B, S, T_p, J, 3)

with S = N for ``agg="mean"`` and N·M for ``agg="all"``. All N·M samples go through the refiner
in one batched forward pass. ``refiner=None`` is the predictor alone.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from prediflow.ops.dct import dct_matrix
from prediflow.ops.padding import pad_last_frame


def flatten_poses(x: Tensor) -> Tensor:
    """(..., T, J, 3) -> (..., T, 3J), joint-major."""
    if x.dim() < 3 or x.shape[-1] != 3:
        raise ValueError(f"expected poses (..., T, J, 3), got shape {tuple(x.shape)}")
    return x.reshape(*x.shape[:-2], x.shape[-2] * 3)


class PrediFlow(nn.Module):
    """Frozen predictor + optional refiner, in the frequency domain.

    Args:
        predictor: a predictor with ``sample(cond (B, L, D), n) -> (B, N, L, D)`` (frozen).
        refiner: a refiner with ``refine(...)`` (CONTRACTS.md) or ``None``.
        t_obs: T_o observed frames.
        t_pred: T_p predicted frames.
        n_coeffs: L DCT coefficients kept.
        robot_cond: whether the refiner takes the robot observation.
    """

    def __init__(
        self,
        predictor: nn.Module,
        refiner: nn.Module | None,
        t_obs: int,
        t_pred: int,
        n_coeffs: int,
        robot_cond: bool,
    ) -> None:
        super().__init__()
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

    def encode(self, x_flat: Tensor) -> Tensor:
        """(..., T, D) -> (..., L, D) with the module's DCT matrix."""
        return torch.matmul(self.dct.to(x_flat.dtype), x_flat)

    def decode_future(self, y: Tensor, n_joints: int) -> Tensor:
        """(..., L, 3J) coefficients -> (..., T_p, J, 3) future poses."""
        x = torch.matmul(self.dct.to(y.dtype).transpose(0, 1), y)  # (..., T, 3J)
        return x[..., self.t_obs :, :].reshape(*x.shape[:-2], self.t_pred, n_joints, 3)

    def condition(self, obs: Tensor) -> Tensor:
        """DCT of the LastFrame-padded observation: (B, T_o', J, 3) -> (B, L, 3J).

        Only the first T_o frames are used, so full windows may be passed.
        """
        if obs.dim() != 4 or obs.shape[-1] != 3:
            raise ValueError(f"observation must be (B, T_o, J, 3), got {tuple(obs.shape)}")
        if obs.shape[1] < self.t_obs:
            raise ValueError(f"observation has {obs.shape[1]} frames, need T_o={self.t_obs}")
        if not torch.isfinite(obs).all():
            raise ValueError("observation contains NaN or inf")
        flat = flatten_poses(obs[:, : self.t_obs])  # (B, T_o, 3J)
        return self.encode(pad_last_frame(flat, self.n_frames))  # (B, L, 3J)

    def conditions(self, human: Tensor, robot: Tensor | None) -> tuple[Tensor, Tensor | None]:
        """C_h and (if ``robot_cond``) C_r; raise if a needed robot stream is missing."""
        cond_h = self.condition(human)
        if not self.robot_cond or self.refiner is None:
            return cond_h, None
        if robot is None:
            raise ValueError("robot_cond=true but no robot observation was given")
        return cond_h, self.condition(robot)

    @torch.inference_mode()
    def sample_dct(
        self,
        human: Tensor,
        robot: Tensor | None,
        n: int,
        m: int = 1,
        agg: str = "mean",
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Coarse and refined DCT samples.

        Returns:
            ``(y_init (B, N, L, D), y (B, S, L, D))``; ``y`` is ``y_init`` without a refiner.
        """
        if n < 1 or m < 1:
            raise ValueError(f"N and M must be >= 1, got N={n}, M={m}")
        cond_h, cond_r = self.conditions(human, robot)
        y_init = self.predictor.sample(cond_h, n, generator=generator)  # (B, N, L, D)
        if self.refiner is None:
            return y_init, y_init
        y = self.refiner.refine(y_init, cond_h, cond_r, m=m, agg=agg, generator=generator)
        return y_init, y

    @torch.inference_mode()
    def predict(
        self,
        human: Tensor,
        robot: Tensor | None = None,
        n: int = 50,
        m: int = 10,
        agg: str = "mean",
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Future human motion samples.

        Args:
            human: (B, T_o, J, 3) or (T_o, J, 3) observed human poses.
            robot: (B, T_o, K, 3) or (T_o, K, 3) observed robot keypoints (if robot_cond).
            n, m, agg: N coarse predictions, M residuals each, aggregation.

        Returns:
            (B, S, T_p, J, 3), or (S, T_p, J, 3) for an unbatched observation.
        """
        single = human.dim() == 3
        if single:
            human = human[None]
            robot = None if robot is None else robot[None]
        _, y = self.sample_dct(human, robot, n, m, agg, generator)
        out = self.decode_future(y, human.shape[2])
        return out[0] if single else out

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, map_location: str | torch.device = "cpu"
    ) -> PrediFlow:
        """Rebuild a trained pipeline from a refiner-run checkpoint (``weights_only=True``)."""
        from prediflow.lit.checkpoints import load_pipeline

        return load_pipeline(path, map_location=map_location)


class StreamingPredictor:
    """Feed frames one at a time (e.g. at 60 Hz); predict once T_o frames are buffered.

    Args:
        model: a :class:`PrediFlow`.
        n, m, agg: sampling settings passed to :meth:`PrediFlow.predict`.
    """

    def __init__(self, model: PrediFlow, n: int = 50, m: int = 10, agg: str = "mean") -> None:
        self.model, self.n, self.m, self.agg = model, n, m, agg
        self._human: deque[Tensor] = deque(maxlen=model.t_obs)
        self._robot: deque[Tensor] = deque(maxlen=model.t_obs)

    @property
    def ready(self) -> bool:
        """Whether T_o frames have been received."""
        return len(self._human) == self.model.t_obs

    def push(self, human: Tensor, robot: Tensor | None = None) -> Tensor | None:
        """Add one frame (human (J, 3), robot (K, 3)); return (S, T_p, J, 3) once ready."""
        if human.dim() != 2 or human.shape[-1] != 3:
            raise ValueError(f"a human frame must be (J, 3), got {tuple(human.shape)}")
        self._human.append(human)
        if robot is not None:
            self._robot.append(robot)
        if not self.ready:
            return None
        robot_obs = (
            torch.stack(list(self._robot)) if len(self._robot) == self.model.t_obs else None
        )
        return self.model.predict(
            torch.stack(list(self._human)), robot_obs, n=self.n, m=self.m, agg=self.agg
        )


def describe(model: PrediFlow) -> dict[str, Any]:
    """Parameter counts of the pipeline's parts."""
    count = lambda mod: 0 if mod is None else sum(p.numel() for p in mod.parameters())  # noqa: E731
    return {"predictor_params": count(model.predictor), "refiner_params": count(model.refiner)}
