"""Fixed-step ODE integration of a velocity field from t = 0 (source) to t = 1 (data).

With step ``h = 1 / n_steps`` and ``t_k = k h``:

* Euler: ``x_{k+1} = x_k + h u(x_k, t_k)``. One step from ``t = 0`` is ``x_1 = x_0 + u(x_0, 0)``,
  PrediFlow's one-step generation (Algorithm 2).
* Midpoint: ``x_{k+1} = x_k + h u(x_k + h/2 u(x_k, t_k), t_k + h/2)`` (second order).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

VelocityFn = Callable[[Tensor, Tensor], Tensor]
METHODS = ("euler", "midpoint")


def _check_solver(n_steps: int, method: str) -> None:
    """Raise ValueError for ``n_steps`` outside [1, 1000] or an unknown method."""
    if not isinstance(n_steps, int) or not 1 <= n_steps <= 1000:
        raise ValueError(f"n_steps must be an int in [1, 1000], got {n_steps!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def integrate(
    velocity_fn: VelocityFn, x0: Tensor, n_steps: int = 1, method: str = "euler"
) -> Tensor:
    """Integrate ``dx/dt = velocity_fn(x, t)`` from ``t = 0`` to ``t = 1``.

    Args:
        velocity_fn: maps ``(x (B, ...), t (B,))`` to a velocity of ``x``'s shape; ``t`` has
            ``x0``'s dtype and device and is the same for the whole batch.
        x0: (B, ...) state at ``t = 0``.
        n_steps: number of equal steps, in [1, 1000].
        method: ``"euler"`` or ``"midpoint"``.

    Returns:
        (B, ...) state at ``t = 1``.

    Raises:
        ValueError: for ``n_steps`` outside [1, 1000] or an unknown method.
    """
    _check_solver(n_steps, method)
    h = 1.0 / n_steps
    x = x0
    ones = torch.ones(x0.shape[0], dtype=x0.dtype, device=x0.device)  # (B,)
    for k in range(n_steps):
        t = ones * (k * h)
        if method == "euler":
            x = x + h * velocity_fn(x, t)
        else:
            x_mid = x + (0.5 * h) * velocity_fn(x, t)
            x = x + h * velocity_fn(x_mid, t + 0.5 * h)
    return x


def solver_times(n_steps: int = 1, method: str = "euler") -> Tensor:
    """The times at which :func:`integrate` evaluates the velocity.

    Euler queries ``t_k = k h``; midpoint also ``t_k + h / 2`` (``h = 1 / n_steps``). One Euler
    step queries only ``t = 0``.

    Returns:
        (S,) sorted float32 times in [0, 1).
    """
    _check_solver(n_steps, method)
    k = torch.arange(n_steps, dtype=torch.float64)
    times = k if method == "euler" else torch.cat([k, k + 0.5]).sort().values
    return (times / n_steps).to(torch.float32)
