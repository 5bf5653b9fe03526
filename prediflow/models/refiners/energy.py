"""Energy-score residual refiner: a one-step generator trained with a strictly proper score.

The second candidate of issue #15 for a one-step refiner that keeps its spread. The network is
PrediFlow's interaction-aware SE-Transformer (C_h and C_init tokens, robot AdaLN in every block)
without a time input; its per-coefficient input tokens are source noise ``Z ~ N(0, I)`` (L, D)
and its output is a scaled residual ``x = f(Z; y_init, C_h, C_r)``. One forward pass per draw,
so sampling costs what one Euler step of the flow refiner costs.

Training minimises the fair energy score (Gneiting & Raftery 2007, Eq. 22; the unbiased ensemble
form of Ferro 2014) of ``k`` draws against the truth ``x_1 = alpha dY``::

    ES = 1/k sum_i ||x_i - x_1||  -  1 / (2 k (k - 1)) sum_{i != j} ||x_i - x_j||

with ``||.||`` the L2 norm of the flattened (L D) residual. The score is strictly proper: its
expectation is lowest when the draws come from the residual's conditional distribution, so,
unlike the flow refiner's one Euler step (which converges to the conditional mean), the
generator is pushed toward the right spread as well as the right centre. Because the DCT-II basis
is orthonormal, the norm of coefficients equals the norm of the trajectory they reconstruct.
"""

from __future__ import annotations

import torch
from torch import Tensor

from prediflow.models.refiners.base import InteractionSETransformerNet, Refiner


def fair_energy_score(draws: Tensor, target: Tensor) -> Tensor:
    """Mean fair energy score of ``k >= 2`` draws per row against the row's target.

    Args:
        draws: (B, k, F) samples.
        target: (B, F) observed values.

    Returns:
        Scalar: the mean over B of ``mean_i ||x_i - y|| - sum_{i != j} ||x_i - x_j|| / (2k(k-1))``.
    """
    if draws.dim() != 3 or target.shape != (draws.shape[0], draws.shape[2]):
        raise ValueError(
            f"need draws (B, k, F) and target (B, F), got {tuple(draws.shape)}, "
            f"{tuple(target.shape)}"
        )
    k = draws.shape[1]
    if k < 2:
        raise ValueError(f"the fair energy score needs k >= 2 draws per row, got {k}")
    accuracy = (draws - target[:, None]).norm(dim=-1).mean(dim=1)  # (B,)
    # Pairwise distances: the diagonal is 0, so the sum over i != j is the full sum. A norm's
    # gradient at 0 is undefined; the diagonal is masked out before the norm.
    diff = draws[:, :, None] - draws[:, None]  # (B, k, k, F)
    off = ~torch.eye(k, dtype=torch.bool, device=draws.device)  # (k, k)
    spread = diff[:, off].norm(dim=-1).sum(dim=1) / (k * (k - 1))  # (B,)
    return (accuracy - 0.5 * spread).mean()


class EnergyRefiner(Refiner):
    """Stochastic one-step residual refiner trained with the fair energy score.

    * Draw: ``Z ~ N(0, I)`` of shape (L, D); the network maps it, with the shared condition
      tokens of its coarse prediction, to ``alpha dY_hat``; ``dY_hat = f(Z) / alpha``.
    * Loss: :func:`fair_energy_score` of ``n_draws`` draws per training window against
      ``alpha dY`` (the M draws of a window share its condition tokens, computed once).
    * At initialisation the output head is zero: every draw is 0 (the coarse prediction itself);
      the spread term then pushes the draws apart while the accuracy term pulls them to the truth.

    Args:
        n_dct: L, DCT coefficients.
        dim: D = 3J human coordinates.
        robot_dim: Dr = 3K robot coordinates, or None (no robot AdaLN).
        latent, depth, n_heads, ff_dim, dropout, se_reduction: the SE-Transformer's size.
        n_draws: k draws per window in the training loss (>= 2).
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
        n_draws: int = 4,
    ) -> None:
        super().__init__(n_dct, dim, robot_dim)
        if not isinstance(n_draws, int) or n_draws < 2:
            raise ValueError(f"n_draws must be an int >= 2, got {n_draws!r}")
        self.n_draws = n_draws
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
            use_time=False,
        )

    def draw(self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None, z: Tensor) -> Tensor:
        """Map source noise to scaled residuals: (B' k, L, D) from (B', L, D) conditions.

        Args:
            y_init: (B', L, D) coarse predictions.
            cond_h: (B', L, D) human conditions.
            cond_r: (B', L, Dr) robot conditions, or None.
            z: (B' k, L, D) source noise, the k rows of each coarse prediction adjacent.

        Returns:
            (B' k, L, D) scaled residuals ``alpha dY_hat``.
        """
        shared = self.net.shared_inputs(y_init, cond_h, cond_r)  # G = B' groups
        return self.net.forward_shared(z, shared)

    def _loss(self, y, y_init, cond_h, cond_r, alpha):
        B, L, D = y.shape
        k = self.n_draws
        x1 = alpha * (y - y_init)  # (B, L, D) scaled residual
        z = torch.randn(B * k, L, D, dtype=y.dtype, device=y.device)  # (B k, L, D)
        x = self.draw(y_init, cond_h, cond_r, z).reshape(B, k, L * D)  # (B, k, L D)
        return fair_energy_score(x, x1.reshape(B, L * D))

    def _sample_residuals(self, y_init, cond_h, cond_r, m, alpha, generator):
        Bn, L, D = y_init.shape
        z = torch.randn(
            Bn * m, L, D, generator=generator, dtype=y_init.dtype, device=y_init.device
        )  # (B N M, L, D), rows (b n, m)
        return self.residuals_from_noise(y_init, cond_h, cond_r, z, alpha)

    def residuals_from_noise(
        self,
        y_init: Tensor,
        cond_h: Tensor,
        cond_r: Tensor | None,
        x0: Tensor,
        alpha: Tensor,
    ) -> Tensor:
        """Given source noise (B' M, L, D), rows (b', m), return (B', M, L, D) residuals."""
        Bn, L, D = y_init.shape
        if x0.shape[0] % Bn:
            raise ValueError(f"x0 has {x0.shape[0]} rows, not a multiple of B N = {Bn}")
        m = x0.shape[0] // Bn
        return (self.draw(y_init, cond_h, cond_r, x0) / alpha).reshape(Bn, m, L, D)
