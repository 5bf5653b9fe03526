"""MeanFlow residual refiner: one step that samples the residual distribution (issue #15)."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from prediflow.flow.meanflow import (
    TIME_DISTS,
    adaptive_loss,
    mean_flow_sample,
    mean_flow_target,
    sample_interval_times,
)
from prediflow.flow.path import sample_path
from prediflow.models.nn import TimestepEmbedding
from prediflow.models.refiners.flow import FlowRefiner

#: The JVP's state tangent in training (:class:`MeanFlowRefiner`'s ``tangent``).
TANGENTS = ("conditional", "model")


class IntervalTimeEmbedding(nn.Module):
    """Embed a time pair: ``E_t(t) + E_h(r - t)`` from a (B, 2) tensor of ``(t, r)``.

    ``E_t`` is the flow net's own time embedding; ``E_h`` embeds the interval length
    ``h = r - t >= 0`` (the paper's ``(t, t - r)`` input, in prediflow's time). Its last Linear
    is zero-initialised, so at initialisation the network is the flow refiner's (a warm start
    from a flow checkpoint only adds ``E_h``).

    Args:
        time_embed: the embedding of ``t`` (kept, with its weights).
        t_scale: time multiplier of ``E_h``'s sinusoid.
    """

    def __init__(self, time_embed: TimestepEmbedding, t_scale: float) -> None:
        super().__init__()
        self.time = time_embed
        self.gap = TimestepEmbedding(time_embed.dim, t_scale)
        nn.init.zeros_(self.gap.mlp[-1].weight)
        nn.init.zeros_(self.gap.mlp[-1].bias)

    def forward(self, tr: Tensor) -> Tensor:
        """Map (B, 2) ``(t, r)`` pairs to (B, latent) embeddings."""
        if tr.dim() != 2 or tr.shape[-1] != 2:
            raise ValueError(f"expected (B, 2) time pairs (t, r), got {tuple(tr.shape)}")
        t, r = tr.unbind(dim=-1)  # (B,), (B,)
        return self.time(t) + self.gap(r - t)


class MeanFlowRefiner(FlowRefiner):
    """Residual refiner trained on the average velocity ``u(Y_t, r, t)`` (MeanFlow).

    The flow refiner (:class:`FlowRefiner`: source ``Y_0 ~ N(0, I)``, data ``x_1 = alpha dY``,
    t = 0 source, t = 1 data, the interaction-aware SE-Transformer with robot AdaLN, C_h and
    C_init tokens) with a second time input: the network's time embedding becomes
    :class:`IntervalTimeEmbedding` of ``(t, r)``. It predicts the average velocity of the
    residual flow from the state ``Y_t`` at ``t`` to ``r >= t`` (:mod:`prediflow.flow.meanflow`).

    * Loss: ``(t, r)`` from :func:`sample_interval_times` (``equal_frac`` of the pairs with
      ``r = t``, the rest ``t < r``; logit-normal or uniform times), ``Y_t = t x_1 + (1 - t) x_0``,
      ``v = x_1 - x_0`` and the target ``sg(v - (t - r) du/dt)`` by one JVP
      (:func:`mean_flow_target`); the squared error is weighted by :func:`adaptive_loss`. Rows
      with ``r = t`` skip the JVP (their target is ``v``): the same loss, computed for a
      quarter of the batch at the JVP's cost (3-4x a forward and backward pass on CPU).
    * Sampling: :func:`mean_flow_sample`, ``n_steps`` intervals from 0 to 1; one step is
      ``dY_hat = (Y_0 + u(Y_0, r=1, t=0)) / alpha``. Unlike the flow refiner's one Euler step,
      which converges to ``E[alpha dY | c]`` for every ``Y_0``, the exact one-step average
      velocity maps each ``Y_0`` to its own end point, so the M residuals keep the spread.
    * :meth:`velocity` is the instantaneous velocity ``u(Y_t, t, t)``.

    At initialisation the output head is zero: ``u = 0`` and the residuals are ``Y_0 / alpha``.

    Args:
        n_dct, dim, robot_dim, latent, depth, n_heads, ff_dim, dropout, se_reduction,
            t_scale: as :class:`FlowRefiner` (``t_scale`` also scales the interval's embedding).
        n_steps: sampling intervals at inference, in [1, 1000] (default 1).
        equal_frac: share of training pairs with ``r = t`` (paper 0.75).
        time_dist: ``"logit_normal"`` or ``"uniform"``.
        time_mu, time_sigma: the logit-normal's location and scale in prediflow's time
            (paper ``lognorm(-0.4, 1.0)`` with t = 1 noise, so ``mu = 0.4`` here).
        adaptive_p: power of the adaptive weight ``(||err||^2 + c)^-p`` (paper 1.0; 0 = plain
            squared error).
        adaptive_c: its constant ``c`` (paper 1e-3).
        boundary_frac: share of training pairs with the whole interval ``(t, r) = (0, 1)``,
            the one-step sampler's (:func:`sample_interval_times`; 0 = the paper's sampling).
        tangent: the JVP's state tangent: ``conditional`` (``x_1 - x_0``, the paper's) or
            ``model`` (the network's own ``u(Y_t, t, t)``, detached: the improved MeanFlow's,
            one more forward pass per ``r != t`` row; best with a warm start, where that
            velocity is already the flow refiner's).
    """

    def __init__(
        self,
        n_dct: int,
        dim: int,
        robot_dim: int | None = None,
        latent: int = 512,
        depth: int = 7,
        n_heads: int = 8,
        ff_dim: int = 1024,
        dropout: float = 0.2,
        se_reduction: int = 4,
        n_steps: int = 1,
        t_scale: float = 1000.0,
        equal_frac: float = 0.75,
        time_dist: str = "logit_normal",
        time_mu: float = 0.4,
        time_sigma: float = 1.0,
        adaptive_p: float = 1.0,
        adaptive_c: float = 1e-3,
        boundary_frac: float = 0.0,
        tangent: str = "conditional",
    ) -> None:
        super().__init__(
            n_dct,
            dim,
            robot_dim,
            latent=latent,
            depth=depth,
            n_heads=n_heads,
            ff_dim=ff_dim,
            dropout=dropout,
            se_reduction=se_reduction,
            n_steps=n_steps,
            solver="euler",
            t_scale=t_scale,
            param="velocity",
            grid_frac=0.0,
        )
        if not 0.0 <= equal_frac <= 1.0:
            raise ValueError(f"equal_frac must be in [0, 1], got {equal_frac!r}")
        if time_dist not in TIME_DISTS:
            raise ValueError(f"time_dist must be one of {TIME_DISTS}, got {time_dist!r}")
        if not time_sigma > 0:
            raise ValueError(f"time_sigma must be > 0, got {time_sigma!r}")
        if not (adaptive_p >= 0 and adaptive_c > 0):
            raise ValueError(
                f"need adaptive_p >= 0 and adaptive_c > 0, got {adaptive_p}, {adaptive_c}"
            )
        if not 0.0 <= boundary_frac <= 1.0 - equal_frac:
            raise ValueError(
                f"boundary_frac must be in [0, 1 - equal_frac], got {boundary_frac!r}"
            )
        if tangent not in TANGENTS:
            raise ValueError(f"tangent must be one of {TANGENTS}, got {tangent!r}")
        self.equal_frac, self.boundary_frac = float(equal_frac), float(boundary_frac)
        self.tangent = tangent
        self.time_dist, self.time_mu, self.time_sigma = (
            time_dist,
            float(time_mu),
            float(time_sigma),
        )
        self.adaptive_p, self.adaptive_c = float(adaptive_p), float(adaptive_c)
        self.net.time_embed = IntervalTimeEmbedding(self.net.time_embed, t_scale)

    def warm_start_state(self, state: dict[str, Tensor]) -> dict[str, Tensor]:
        """A :class:`FlowRefiner`'s state for this refiner: its time embedding becomes
        :class:`IntervalTimeEmbedding`'s ``time``; the interval's ``gap`` keeps its zero init,
        so the warm-started network starts as the flow refiner it came from."""
        flow_prefix, here = "net.time_embed.", "net.time_embed.time."
        renamed = {}
        for key, value in state.items():
            wrapped = key.startswith(flow_prefix) and not key.startswith(
                (here, "net.time_embed.gap.")
            )
            renamed[here + key[len(flow_prefix) :] if wrapped else key] = value
        return renamed

    def average_velocity(
        self,
        y_t: Tensor,
        r: Tensor,
        t: Tensor,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None,
    ) -> Tensor:
        """Evaluate ``u_theta(Y_t, r, t; C_init, C_h, C_r)``: (B, L, D); ``r``, ``t`` are (B,)."""
        return self.net(y_t, y_init, cond_h, cond_r, torch.stack([t, r], dim=-1))

    def velocity(
        self, y_t: Tensor, t: Tensor, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None
    ) -> Tensor:
        """The instantaneous velocity ``u_theta(Y_t, t, t)`` (the interval of length 0)."""
        return self.average_velocity(y_t, t, t, y_init, cond_h, cond_r)

    def _loss(self, y, y_init, cond_h, cond_r, alpha):
        x1 = alpha * (y - y_init)  # (B, L, D) scaled residual, the "data"
        x0 = torch.randn_like(x1)  # (B, L, D) source noise
        t, r = sample_interval_times(
            x1.shape[0],
            self.equal_frac,
            self.time_dist,
            self.time_mu,
            self.time_sigma,
            boundary_frac=self.boundary_frac,
            dtype=x1.dtype,
            device=x1.device,
        )  # (B,), (B,)
        path = sample_path(x1, x0, t)
        z, v = path.x_t, path.target_velocity  # (B, L, D) each
        errs = []
        eq = r == t  # (B,) rows trained by plain flow matching: no JVP needed
        if eq.any():
            h_r = None if cond_r is None else cond_r[eq]
            errs.append(self.velocity(z[eq], t[eq], y_init[eq], cond_h[eq], h_r) - v[eq])
        d = ~eq
        if d.any():
            y_d, h_d = y_init[d], cond_h[d]
            r_d = None if cond_r is None else cond_r[d]
            tangent = None
            if self.tangent == "model":
                with torch.no_grad():
                    tangent = self.velocity(z[d], t[d], y_d, h_d, r_d)
            u, target = mean_flow_target(
                lambda zz, rr, tt: self.average_velocity(zz, rr, tt, y_d, h_d, r_d),
                z[d],
                r[d],
                t[d],
                v[d],
                tangent,
            )
            errs.append(u - target)
        return adaptive_loss(torch.cat(errs), self.adaptive_p, self.adaptive_c)

    def _transport(self, x0: Tensor, net: Callable[[Tensor, Tensor], Tensor]) -> Tensor:
        """Step the average velocity from ``x0`` (t = 0) to 1 in ``n_steps`` intervals.

        The sampler of :meth:`refine` and :mod:`prediflow.export` (through
        :meth:`FlowRefiner.residuals_from_noise`, with the shared per-coarse-prediction inputs):
        one step is ``x0 + u(x0, r=1, t=0)``, not the flow's Euler step of ``u(x0, 0, 0)``.
        """
        return mean_flow_sample(
            lambda z, r, t: net(z, torch.stack([t, r], dim=-1)), x0, self.n_steps
        )
