"""What callers pass to a :class:`~prediflow.pipeline.PrediFlow`, checked with clear errors.

Observations (tensors or numpy arrays of poses), sample counts N and M, the aggregation mode,
and :class:`Deployment`, the sampling settings a model file ships with. Every check raises
``TypeError``/``ValueError`` naming the argument and the expected shape or range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from prediflow.models.refiners.base import AGGREGATIONS


def flatten_poses(x: Tensor) -> Tensor:
    """(..., T, J, 3) -> (..., T, 3J), joint-major."""
    if x.dim() < 3 or x.shape[-1] != 3:
        raise ValueError(f"expected poses (..., T, J, 3), got shape {tuple(x.shape)}")
    return x.reshape(*x.shape[:-2], x.shape[-2] * 3)


def is_real_dtype(dtype: torch.dtype) -> bool:
    """Whether a torch dtype is a float or integer dtype (not bool, not complex)."""
    return dtype != torch.bool and not dtype.is_complex


def all_finite(x: Tensor) -> bool:
    """Whether every element of ``x`` is finite (integer tensors always are)."""
    return not x.is_floating_point() or bool(torch.isfinite(x).all())


def as_tensor(x: Any, name: str, like: Tensor) -> Tensor:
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
        if not is_real_dtype(x.dtype):
            raise TypeError(f"{name} must be a float or integer tensor, got dtype {x.dtype}")
        src = x
    else:
        raise TypeError(
            f"{name} must be a torch.Tensor or numpy.ndarray of poses, got {type(x).__name__}"
        )
    if not all_finite(src):
        raise ValueError(f"{name} contains NaN or inf")
    out = src.to(device=like.device, dtype=like.dtype)
    if not all_finite(out):
        biggest = src.abs().max().item()
        raise ValueError(
            f"{name} has values beyond the range of {like.dtype} (max |x| = {biggest:.3g}); "
            "poses are expected in metres"
        )
    return out


def as_count(value: Any, name: str) -> int:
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


def check_agg(agg: Any) -> str:
    """Validate the aggregation mode: ``"mean"`` or ``"all"``."""
    if not isinstance(agg, str) or agg not in AGGREGATIONS:
        raise ValueError(f'agg must be "mean" or "all", got {agg!r}')
    return agg


def check_poses(obs: Tensor, name: str, t_obs: int) -> None:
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


def check_robot_matches(human: Tensor, robot: Tensor) -> None:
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


def check_count(got: int, want: int, name: str, what: str, t_obs: int) -> None:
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


def check_finite_output(x: Tensor, what: str, human: Tensor) -> None:
    """Raise if a computed tensor overflowed although the (finite) input did not.

    Args:
        x: the computed tensor (DCT coefficients or poses).
        what: what ``x`` is, for the message.
        human: the (finite) input, to report its largest magnitude.
    """
    if not all_finite(x):
        biggest = human.abs().max().item() if human.numel() else 0.0
        raise ValueError(
            f"{what} is not finite (NaN or inf) although the input is: the input is probably "
            f"out of range (positions are expected in metres; largest |value| = {biggest:.3g})"
        )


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
        as_count(self.n, "deploy.n")
        as_count(self.m, "deploy.m")
        check_agg(self.agg)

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
            as_count(self.n if n is None else n, "n"),
            as_count(self.m if m is None else m, "m"),
            check_agg(self.agg if agg is None else agg),
        )
