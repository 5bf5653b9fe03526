"""PrediFlow's refiner: residual flow matching with an interaction-aware SE-Transformer."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from prediflow.flow import flow_matching_loss, integrate, sample_path, sample_times, solver_times
from prediflow.flow.solver import METHODS
from prediflow.models.refiners.base import InteractionSETransformerNet, Refiner


class FlowRefiner(Refiner):
    """Stochastic residual refiner trained by flow matching (paper Sec. III-B/C, Algorithms 1-2).

    * Source and convention: ``x_0 = Y_0 ~ N(0, I)`` is pure Gaussian noise of shape (L, D) (not
      the draft plus noise); ``t = 0`` is the source and ``t = 1`` the data (flow_matching
      convention).
    * Data: the scaled residual ``x_1 = alpha dY`` with ``dY = Y - Y_init``. ``alpha`` is the
      persistent buffer ``self.alpha`` (in the ``state_dict``, hence in every checkpoint), set
      with :meth:`set_alpha` to ``1 / std`` of training residuals (``estimate_alpha``) so that
      ``alpha dY`` has unit variance. ``loss`` raises if it was never set.
    * Loss (Eqs. 5-6): ``Y_t = t alpha dY + (1 - t) Y_0``, ``t ~ U[0, 1]``,
      ``L = mean ||u_theta(Y_t, C_init, C_h, C_r, t) - (alpha dY - Y_0)||^2``.
    * Sampling: integrate ``dY_t/dt = u_theta`` from ``t = 0`` to 1 with ``n_steps`` fixed steps
      of ``solver`` (default one Euler step, the paper's ``dY_hat = (Y_0 + u_theta(Y_0, 0)) /
      alpha``), then ``dY_hat = Y_1 / alpha``. All B N M draws go through one batched pass.
    * Known limitation of one step: at the optimum ``u*(x, c, 0) = E[x_1 - x_0 | x_0 = x, c] =
      E[alpha dY | c] - x`` because ``x_0`` is independent of ``(x_1, c)``, so one Euler step
      returns ``Y_0 + u*(Y_0, c, 0) = E[alpha dY | c]`` for every ``Y_0``: the one-step refiner
      collapses toward a conditional-mean regressor and its M residuals lose their spread (what
      spread remains is approximation error). ``n_steps > 1`` follows the curved marginal flow
      and restores stochasticity.

    * Fast path (issue #17): the M draws of one coarse prediction share ``y_init``, ``C_h``,
      ``C_r`` and, at every solver step, ``t``; sampling embeds those once per coarse prediction
      (:meth:`InteractionSETransformerNet.shared_inputs`) and broadcasts them to its M rows.
      ``share_conditions = False`` (an attribute, not a config key) recomputes them for each of
      the B N M rows, the original path, kept for parity tests and benchmarks; both agree to
      float32 rounding (``tests/models/test_fast_inference.py``). Training is unchanged.

    At initialisation the output head is zero, so ``u = 0``, ``Y_1 = Y_0`` for any solver and the
    residuals are ``Y_0 / alpha`` (pure scaled noise).

    Args:
        n_dct: L, DCT coefficients.
        dim: D = 3J human coordinates.
        robot_dim: Dr = 3K robot coordinates, or None ("Stochastic Refiner", no robot AdaLN).
        latent: token size (paper 512).
        depth: SE-Transformer blocks, odd (paper 7).
        n_heads: attention heads.
        ff_dim: FFN hidden size.
        dropout: dropout probability.
        se_reduction: SE reduction ratio.
        n_steps: ODE steps at inference, in [1, 1000] (paper 1).
        solver: ``"euler"`` or ``"midpoint"``.
        t_scale: time multiplier of the sinusoidal embedding (``t in [0, 1]``).
        param: ``"velocity"`` (the paper: the network is u) or ``"data"`` (it predicts x_1;
            see :meth:`velocity`). Inference and ``n_steps`` work the same for both.
        grid_frac: share of training times drawn from the solver's own query times (one Euler
            step: ``t = 0``) instead of ``U[0, 1)``; 0 is the paper's uniform sampling. One-step
            inference only ever evaluates ``u(., 0)``, which uniform sampling trains on a
            vanishing share of the batch (``docs/method.md``).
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
        solver: str = "euler",
        t_scale: float = 1000.0,
        param: str = "velocity",
        grid_frac: float = 0.0,
    ) -> None:
        super().__init__(n_dct, dim, robot_dim)
        if param not in ("velocity", "data"):
            raise ValueError(f"param must be 'velocity' or 'data', got {param!r}")
        self.param = param
        if not isinstance(n_steps, int) or not 1 <= n_steps <= 1000:
            raise ValueError(f"n_steps must be an int in [1, 1000], got {n_steps!r}")
        if solver not in METHODS:
            raise ValueError(f"solver must be one of {METHODS}, got {solver!r}")
        self.n_steps, self.solver = n_steps, solver
        if not 0.0 <= grid_frac <= 1.0:
            raise ValueError(f"grid_frac must be in [0, 1], got {grid_frac!r}")
        self.grid_frac = float(grid_frac)
        self.net = InteractionSETransformerNet(
            n_dct,
            dim,
            robot_dim,
            latent=latent,
            depth=depth,
            n_heads=n_heads,
            ff_dim=ff_dim,
            dropout=dropout,
            se_reduction=se_reduction,
            t_scale=t_scale,
            use_time=True,
        )
        self.share_conditions = True

    def velocity(
        self, y_t: Tensor, t: Tensor, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None
    ) -> Tensor:
        """Evaluate ``u_theta(Y_t, C_init, C_h, C_r, t)``: (B, L, D) from (B, L, D) and t (B,).

        With ``param="data"`` the network predicts the data point x̂_1 and the velocity is
        ``(x̂_1 - Y_t) / (1 - t)`` (clamped near t = 1): the same family of flows, but one Euler
        step from t = 0 returns x̂_1 itself, which a regression learns in far fewer steps.
        """
        return self._as_velocity(self.net(y_t, y_init, cond_h, cond_r, t), y_t, t)

    def _as_velocity(self, out: Tensor, y_t: Tensor, t: Tensor) -> Tensor:
        """The velocity from the net's (B, L, D) output (itself, or from x̂_1) at times t (B,)."""
        if self.param == "velocity":
            return out
        return (out - y_t) / (1.0 - t).clamp_min(0.05)[:, None, None]

    def _loss(self, y, y_init, cond_h, cond_r, alpha):
        x1 = alpha * (y - y_init)  # (B, L, D) scaled residual, the "data"
        x0 = torch.randn_like(x1)  # (B, L, D) source noise
        grid = solver_times(self.n_steps, self.solver) if self.grid_frac > 0 else None
        t = sample_times(
            x1.shape[0], grid, self.grid_frac, dtype=x1.dtype, device=x1.device
        )  # (B,)
        path = sample_path(x1, x0, t)
        if self.param == "data":  # the velocity loss weighted by (1 - t)^2: an x_1 regression
            return flow_matching_loss(self.net(path.x_t, y_init, cond_h, cond_r, t), x1)
        return flow_matching_loss(
            self.velocity(path.x_t, t, y_init, cond_h, cond_r), path.target_velocity
        )

    def _sample_residuals(self, y_init, cond_h, cond_r, m, alpha, generator):
        Bn, L, D = y_init.shape
        # Row order (b n, m): the M draws of one coarse prediction are contiguous.
        x0 = torch.randn(
            Bn * m, L, D, generator=generator, dtype=y_init.dtype, device=y_init.device
        )  # (B N M, L, D)
        return self.residuals_from_noise(y_init, cond_h, cond_r, x0, alpha)

    def residuals_from_noise(
        self,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None,
        x0: Tensor,
        alpha: Tensor,
    ) -> Tensor:
        """Integrate given source noise to unscaled residuals (no validation, no randomness).

        Args:
            y_init: (B', L, D) coarse predictions (B' = B N).
            cond_h: (B', L, D) human condition of each coarse prediction.
            cond_r: (B', L, Dr) robot condition, or None.
            x0: (B' M, L, D) source noise ``Y_0``, row order (b', m).
            alpha: the residual scale (``self.alpha``).

        Returns:
            (B', M, L, D) residuals ``dY = Y_1 / alpha``.
        """
        Bn, L, D = y_init.shape
        if x0.shape[0] % Bn:
            raise ValueError(f"x0 has {x0.shape[0]} rows, not a multiple of B N = {Bn}")
        m = x0.shape[0] // Bn
        x1 = self._transport(x0, self._grouped_net(y_init, cond_h, cond_r, m))  # (B N M, L, D)
        return (x1 / alpha).reshape(Bn, m, L, D)  # (B N, M, L, D)

    def _grouped_net(
        self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None, m: int
    ) -> Callable[[Tensor, Tensor], Tensor]:
        """``net(x (B N M, L, D), time (B N M, ...))`` for the M rows of each coarse prediction.

        With ``share_conditions`` the condition tokens and AdaLN vectors are computed once per
        coarse prediction and the time of its first row is used for all M (the solvers step
        every row at the same time); otherwise every input is repeated M times (the original
        path, kept for parity tests and benchmarks).
        """
        if self.share_conditions:
            shared = self.net.shared_inputs(y_init, cond_h, cond_r)  # G = B N groups

            def net(x: Tensor, time: Tensor) -> Tensor:
                per_group = time.reshape(shared.groups, m, *time.shape[1:])[:, 0]  # (G, ...)
                return self.net.forward_shared(x, shared, per_group)

            return net
        y_rep = y_init.repeat_interleave(m, dim=0)  # (B N M, L, D)
        h_rep = cond_h.repeat_interleave(m, dim=0)  # (B N M, L, D)
        r_rep = None if cond_r is None else cond_r.repeat_interleave(m, dim=0)
        return lambda x, time: self.net(x, y_rep, h_rep, r_rep, time)

    def _transport(self, x0: Tensor, net: Callable[[Tensor, Tensor], Tensor]) -> Tensor:
        """Integrate the velocity from the source ``x0`` (t = 0) to t = 1 with the solver."""
        return integrate(
            lambda x, t: self._as_velocity(net(x, t), x, t), x0, self.n_steps, self.solver
        )
