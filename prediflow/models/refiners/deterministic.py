"""Deterministic ablation refiner (refiner=det): the same network regressing the residual."""

from __future__ import annotations

from torch import Tensor

from prediflow.models.refiners.base import InteractionSETransformerNet, RegressionRefiner


class DeterministicRefiner(RegressionRefiner):
    """Regress ``alpha dY`` with PrediFlow's interaction-aware SE-Transformer (no flow).

    The network is :class:`InteractionSETransformerNet` without a time input; its L coefficient
    tokens are the embedded ``y_init`` coefficients (there are no noisy tokens). Loss:
    ``mean (f(y_init, C_h, C_r) - alpha dY)^2``; ``alpha`` is the same persistent buffer as in
    :class:`FlowRefiner`. ``refine`` returns ``y_init + f / alpha``: deterministic, ``m`` is
    validated but ignored, and ``agg="all"`` also gives S = N. The output head is zero at
    initialisation, so ``refine`` returns ``y_init`` exactly.

    Args:
        n_dct: L, DCT coefficients.
        dim: D = 3J human coordinates.
        robot_dim: Dr = 3K robot coordinates, or None.
        latent: token size.
        depth: SE-Transformer blocks, odd.
        n_heads: attention heads.
        ff_dim: FFN hidden size.
        dropout: dropout probability.
        se_reduction: SE reduction ratio.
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
    ) -> None:
        super().__init__(n_dct, dim, robot_dim)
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

    def predict_scaled_residual(
        self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None
    ) -> Tensor:
        """Predict ``alpha dY``: (B, L, D)."""
        return self.net(y_init, y_init, cond_h, cond_r)
