"""MeanFlow: average velocities for one-step generation [Geng et al. 2025, arXiv 2505.13447].

Convention (prediflow's, as :mod:`prediflow.flow.path`): ``t = 0`` is the source (noise) and
``t = 1`` the data, on the linear path ``z_t = t x_1 + (1 - t) x_0`` with conditional velocity
``v = x_1 - x_0``. The average velocity of the marginal flow over an interval is

    u(z_t, r, t) = 1 / (r - t) int_t^r v(z_s, s) ds,     so   z_r = z_t + (r - t) u(z_t, r, t),

with ``z_t`` the state at the interval's start ``t`` and ``r`` the other end. Sampling runs from
noise to data, so here ``r >= t`` (the paper writes its path the other way round, t = 1 noise,
and has ``r <= t``); the formulas are the same, only the order of the two times differs. One
step over the whole interval is ``z_1 = z_0 + u(z_0, r=1, t=0)``.

MeanFlow identity (differentiate ``(t - r) u(z_t, r, t) = int_r^t v ds`` in ``t``, ``r`` fixed):

    u(z_t, r, t) = v(z_t, t) - (t - r) d/dt u(z_t, r, t),
    d/dt u = v . dz u + dt u,

one Jacobian-vector product of ``u`` with tangents ``(v, 0, 1)`` for ``(z, r, t)``. Training
regresses ``u_theta`` on ``sg(v - (t - r) JVP)`` with ``v`` the conditional velocity of the
pair. At ``r = t`` the target is ``v`` itself: plain flow matching of the instantaneous velocity.

Why one step keeps the spread: plain flow matching's one Euler step returns
``z_0 + v(z_0, 0) = E[x_1]`` (``docs/method.md``), while ``z_0 + u(z_0, 1, 0)`` is the end point of
the ODE trajectory through ``z_0``, a sample of the data distribution (tests/flow/test_meanflow.py
checks both on a Gaussian-to-Gaussian flow where ``u`` is known in closed form).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor
from torch.func import jvp
from torch.nn.attention import SDPBackend, sdpa_kernel

#: ``u(z (B, ...), r (B,), t (B,)) -> (B, ...)``, the average velocity from ``t`` to ``r``.
AverageVelocityFn = Callable[[Tensor, Tensor, Tensor], Tensor]
TIME_DISTS = ("logit_normal", "uniform")


def sample_base_times(
    batch: int,
    dist: str = "logit_normal",
    mu: float = 0.4,
    sigma: float = 1.0,
    *,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Draw times in (0, 1): ``sigmoid(N(mu, sigma^2))`` (logit-normal) or ``U[0, 1)``.

    Args:
        batch: B, the number of times.
        dist: ``"logit_normal"`` or ``"uniform"``.
        mu, sigma: location and scale of the logit-normal, in prediflow's time (t = 1 data).
            The paper's ``lognorm(-0.4, 1.0)`` (its t = 1 is noise) is ``mu = 0.4`` here, since
            ``logit(1 - s) = -logit(s)``.

    Returns:
        (B,) times.

    Raises:
        ValueError: for an unknown ``dist`` or ``sigma <= 0``.
    """
    if dist not in TIME_DISTS:
        raise ValueError(f"time distribution must be one of {TIME_DISTS}, got {dist!r}")
    if dist == "uniform":
        return torch.rand(batch, dtype=dtype, device=device, generator=generator)
    if not (math.isfinite(sigma) and sigma > 0 and math.isfinite(mu)):
        raise ValueError(f"logit-normal needs a finite mu and sigma > 0, got {mu}, {sigma}")
    eps = torch.randn(batch, dtype=dtype, device=device, generator=generator)  # (B,)
    return torch.sigmoid(mu + sigma * eps)


def sample_interval_times(
    batch: int,
    equal_frac: float = 0.75,
    dist: str = "logit_normal",
    mu: float = 0.4,
    sigma: float = 1.0,
    *,
    boundary_frac: float = 0.0,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor]:
    """Draw MeanFlow training intervals ``(t, r)`` with ``t <= r`` (start at the noise side).

    Two times are drawn from :func:`sample_base_times`; ``t`` is the smaller and ``r`` the
    larger. Exactly ``round(equal_frac * B)`` rows, at random positions, get ``r = t`` (flow
    matching of the instantaneous velocity); the paper's default is 75 % (it ablates the share
    of ``r != t`` pairs: 0 % fails in one step, 25 % is best). Another ``round(boundary_frac *
    B)`` rows get the whole interval ``(t, r) = (0, 1)``: the one-step sampler's own interval,
    which two independent times almost never span (prediflow's choice for short budgets, after
    Kim et al. 2025, arXiv 2511.19065: long intervals are what one step needs).

    Args:
        batch: B.
        equal_frac: share of pairs with ``r = t``, in [0, 1].
        dist, mu, sigma: the time distribution (:func:`sample_base_times`).
        boundary_frac: share of pairs ``(0, 1)``, in [0, 1 - equal_frac].

    Returns:
        ``(t, r)``, each (B,), with ``0 <= t <= r <= 1``.
    """
    if not 0.0 <= equal_frac <= 1.0:
        raise ValueError(f"equal_frac must be in [0, 1], got {equal_frac}")
    if not 0.0 <= boundary_frac <= 1.0 - equal_frac:
        raise ValueError(
            f"boundary_frac must be in [0, 1 - equal_frac = {1.0 - equal_frac:g}], "
            f"got {boundary_frac}"
        )
    kw = dict(dtype=dtype, device=device, generator=generator)
    a = sample_base_times(batch, dist, mu, sigma, **kw)  # (B,)
    b = sample_base_times(batch, dist, mu, sigma, **kw)  # (B,)
    t, r = torch.minimum(a, b), torch.maximum(a, b)
    n_equal = int(round(equal_frac * batch))
    perm = torch.randperm(batch, device=device, generator=generator)
    equal = torch.zeros(batch, dtype=torch.bool, device=t.device)
    equal[perm[:n_equal].to(t.device)] = True
    r = torch.where(equal, t, r)
    n_boundary = int(round(boundary_frac * batch))
    if n_boundary:
        whole = perm[n_equal : n_equal + n_boundary].to(t.device)
        t, r = t.index_fill(0, whole, 0.0), r.index_fill(0, whole, 1.0)
    return t, r


def mean_flow_target(
    u_fn: AverageVelocityFn,
    z: Tensor,
    r: Tensor,
    t: Tensor,
    v: Tensor,
    tangent: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Evaluate ``u(z, r, t)`` and the MeanFlow target ``sg(v - (t - r) du/dt)`` in one JVP.

    ``du/dt = v . dz u + dt u`` is the forward-mode derivative of ``u_fn`` along the tangents
    ``(v, 0, 1)`` of ``(z, r, t)`` (``torch.func.jvp``). Tensors ``u_fn`` closes over (the
    conditions, the network's parameters) get no tangent. The first output keeps its graph
    (regular autograd through the JVP's primal), the target is detached.

    The JVP runs with scaled-dot-product attention restricted to the math kernel: the fused
    kernels have no forward-mode derivative (torch 2.13's CPU flash kernel raises
    ``NotImplementedError`` under ``jvp``); the context is a no-op for nets without attention.

    Args:
        u_fn: the average velocity ``u(z (B, ...), r (B,), t (B,))``.
        z: (B, ...) states at time ``t``.
        r: (B,) interval ends.
        t: (B,) interval starts (the states' times).
        v: (B, ...) velocities along which ``z`` moves, ``dz/dt`` (the conditional velocity
            ``x_1 - x_0`` in training; the marginal one in the analytic tests).
        tangent: (B, ...) the ``z`` tangent of the JVP instead of ``v``, e.g. the network's own
            instantaneous velocity ``u(z, t, t)`` (detached): the improved MeanFlow's choice
            (Geng et al., arXiv 2512.02012), an estimate of the marginal velocity with less
            variance than ``x_1 - x_0``. The target keeps ``v`` as its first term.

    Returns:
        ``(u, target)``, both (B, ...): ``u_fn(z, r, t)`` with its graph, and the detached
        ``v - (t - r) du/dt``.
    """
    tangent = v if tangent is None else tangent.detach()
    if z.shape != v.shape or tangent.shape != z.shape:
        raise ValueError(
            f"z {tuple(z.shape)}, v {tuple(v.shape)} and the tangent {tuple(tangent.shape)} "
            "must match"
        )
    if r.shape != (z.shape[0],) or t.shape != (z.shape[0],):
        raise ValueError(
            f"r and t must have shape ({z.shape[0]},), got {tuple(r.shape)}, {tuple(t.shape)}"
        )
    with sdpa_kernel([SDPBackend.MATH]):
        u, dudt = jvp(u_fn, (z, r, t), (tangent, torch.zeros_like(r), torch.ones_like(t)))
    gap = (t - r).to(z.dtype).view(-1, *([1] * (z.dim() - 1)))  # (B, 1, ..., 1)
    return u, (v - gap * dudt).detach()


def adaptive_loss(err: Tensor, p: float = 1.0, c: float = 1e-3) -> Tensor:
    """Weight the squared error adaptively: ``mean_b sg(w_b) ||err_b||^2``.

    ``w_b = (||err_b||^2 + c)^-p`` is MeanFlow's loss weighting (after consistency-model
    practice): with ``p = 1 - gamma`` it behaves like ``||err||^(2 gamma)``; ``p = 0`` is the
    squared L2 loss, ``p = 0.5`` a Pseudo-Huber loss, ``p = 1`` (the paper's ImageNet default and
    best ablation) a scale-free, log-like loss that keeps a few large-error samples from
    dominating the batch.
    ``||err_b||^2`` is the squared norm over all non-batch dimensions (a sum, as in the paper).

    Args:
        err: (B, ...) prediction minus target.
        p: the weighting power, ``>= 0``.
        c: the small constant that bounds the weight, ``> 0``.

    Returns:
        Scalar loss.
    """
    if not (p >= 0 and c > 0):
        raise ValueError(f"adaptive loss needs p >= 0 and c > 0, got p={p}, c={c}")
    sq = err.pow(2).flatten(1).sum(dim=1)  # (B,)
    if p == 0:
        return sq.mean()
    w = (sq.detach() + c).pow(-p)  # (B,), stop-gradient on the weight
    return (w * sq).mean()


def mean_flow_sample(u_fn: AverageVelocityFn, x0: Tensor, n_steps: int = 1) -> Tensor:
    """Step the average velocity from ``t = 0`` (noise) to ``1`` (data) in ``n_steps`` intervals.

    ``z_{k+1} = z_k + h u(z_k, r=t_{k+1}, t=t_k)`` with ``t_k = k h``, ``h = 1 / n_steps``; one
    step is ``z_1 = z_0 + u(z_0, 1, 0)``. With the exact ``u`` every ``n_steps`` lands on the
    same point (the ODE's end point); a learnt ``u`` may gain from more, shorter intervals.

    Args:
        u_fn: the average velocity ``u(z, r, t)``; ``r`` and ``t`` have ``x0``'s dtype and device.
        x0: (B, ...) source samples.
        n_steps: number of intervals, in [1, 1000].

    Returns:
        (B, ...) samples at ``t = 1``.
    """
    if not isinstance(n_steps, int) or not 1 <= n_steps <= 1000:
        raise ValueError(f"n_steps must be an int in [1, 1000], got {n_steps!r}")
    ones = torch.ones(x0.shape[0], dtype=x0.dtype, device=x0.device)  # (B,)
    z = x0
    for k in range(n_steps):
        t, r = ones * (k / n_steps), ones * ((k + 1) / n_steps)
        z = z + (1.0 / n_steps) * u_fn(z, r, t)
    return z
