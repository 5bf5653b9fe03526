"""The linear (optimal-transport) probability path of flow matching [Lipman et al. 2023].

Convention (facebookresearch/flow_matching): ``t = 0`` is the source (``x_0 ~ N(0, I)``) and
``t = 1`` the data. The path and its conditional target velocity are (PrediFlow Eqs. 2-3)::

    x_t = t x_1 + (1 - t) x_0,        u*(x_t | x_0, x_1) = x_1 - x_0,

and the loss is ``E_{t, x_0, x_1} ||u_theta(x_t, t) - (x_1 - x_0)||^2``. PrediFlow applies it to
scaled residuals ``x_1 = alpha * (Y - Y_init)`` with ``alpha`` from :func:`estimate_alpha`
(Eqs. 5-6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class PathSample:
    """A point on the linear path and its target velocity.

    Attributes:
        x_t: (B, ...) interpolant ``t x_1 + (1 - t) x_0``.
        target_velocity: (B, ...) ``x_1 - x_0``.
    """

    x_t: Tensor
    target_velocity: Tensor


def sample_path(x1: Tensor, x0: Tensor, t: Tensor) -> PathSample:
    """Interpolate between source and data at per-sample times.

    Args:
        x1: (B, ...) data samples (t = 1).
        x0: (B, ...) source samples (t = 0), same shape as ``x1``.
        t: (B,) times in [0, 1].

    Returns:
        :class:`PathSample` with ``x_t = t x1 + (1 - t) x0`` and ``target_velocity = x1 - x0``.

    Raises:
        ValueError: if the shapes disagree.
    """
    if x1.shape != x0.shape:
        raise ValueError(f"x1 {tuple(x1.shape)} and x0 {tuple(x0.shape)} must match")
    if t.shape != (x1.shape[0],):
        raise ValueError(f"t must have shape ({x1.shape[0]},), got {tuple(t.shape)}")
    tb = t.to(x1.dtype).view(-1, *([1] * (x1.dim() - 1)))  # (B, 1, ..., 1)
    return PathSample(x_t=tb * x1 + (1 - tb) * x0, target_velocity=x1 - x0)


def sample_times(
    batch: int,
    grid: Tensor | None = None,
    grid_frac: float = 0.0,
    *,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """Training times: ``t ~ U[0, 1)``, except a ``grid_frac`` share drawn from ``grid``.

    ``grid_frac = 0`` is the paper's uniform sampling. With ``grid`` the times a fixed-step
    solver queries (``solver_times``; one Euler step queries only ``t = 0``), ``grid_frac > 0``
    spends that share of the training signal exactly where inference evaluates the velocity,
    while the uniform rest keeps the whole flow trained (so other ``n_steps`` still work).

    Args:
        batch: B, number of times.
        grid: (S,) candidate times, drawn uniformly; required when ``grid_frac > 0``.
        grid_frac: share of the batch (in expectation) drawn from ``grid``, in [0, 1].

    Returns:
        (B,) times in [0, 1].
    """
    if not 0.0 <= grid_frac <= 1.0:
        raise ValueError(f"grid_frac must be in [0, 1], got {grid_frac}")
    t = torch.rand(batch, dtype=dtype, device=device)  # (B,)
    if grid_frac == 0.0:
        return t
    if grid is None or grid.numel() == 0:
        raise ValueError("grid_frac > 0 needs a non-empty grid of times")
    grid = grid.to(dtype=dtype, device=t.device)
    on_grid = torch.rand(batch, device=t.device) < grid_frac  # (B,)
    pick = grid[torch.randint(grid.numel(), (batch,), device=t.device)]  # (B,)
    return torch.where(on_grid, pick, t)


def flow_matching_loss(u_pred: Tensor, target: Tensor) -> Tensor:
    """Mean squared error between predicted and target velocities (mean over all elements).

    Args:
        u_pred: (B, ...) predicted velocity.
        target: (B, ...) target velocity.

    Returns:
        Scalar loss.
    """
    if u_pred.shape != target.shape:
        raise ValueError(f"u_pred {tuple(u_pred.shape)} and target {tuple(target.shape)} differ")
    return (u_pred - target).pow(2).mean()


def estimate_alpha(residuals: Tensor) -> float:
    """Choose ``alpha = 1 / std(residuals)`` so that ``alpha * residuals`` has unit variance.

    The standard deviation is pooled over *all* elements (windows, coefficients and coordinates
    together, unbiased estimator), so a single scalar is returned, as in the paper.

    Args:
        residuals: (N, L, D) training residuals ``Y - Y_init`` (any shape is accepted).

    Returns:
        ``alpha`` as a Python float.

    Raises:
        ValueError: if there are fewer than two elements, or the std is zero or not finite.
    """
    if residuals.numel() < 2:
        raise ValueError("need at least two residual elements to estimate alpha")
    std = residuals.detach().to(torch.float64).std().item()
    if not math.isfinite(std) or std == 0.0:
        raise ValueError(f"residual std must be finite and non-zero, got {std}")
    return 1.0 / std
