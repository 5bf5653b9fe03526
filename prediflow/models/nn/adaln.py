"""Adaptive layer norm with zero-initialised modulation (AdaLN-Zero, Peebles & Xie 2023, DiT).

A condition vector ``c`` (B, C) gives per-sample, per-channel parameters through
``SiLU -> Linear(C, n_chunks * D)``; a block then uses ``modulate(LN(x), shift, scale)`` after
each layer norm and multiplies each residual branch by a ``gate``. The Linear is zero-initialised
so that every shift, scale and gate is 0 at initialisation: the modulated LN is the plain LN and
every gated branch contributes nothing.
"""

from __future__ import annotations

from torch import Tensor, nn


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """Apply a per-sample affine modulation: ``x * (1 + scale) + shift``.

    Args:
        x: (B, T, D) token features.
        shift: (B, D) shift, broadcast over tokens.
        scale: (B, D) scale offset, broadcast over tokens.

    Returns:
        (B, T, D) modulated features.
    """
    return x * (1 + scale[:, None]) + shift[:, None]


class AdaLNModulation(nn.Module):
    """Produce ``n_chunks`` modulation vectors of size D from a condition: SiLU -> Linear (zero).

    Args:
        cond_dim: C, the size of the condition vector.
        dim: D, the size of each modulation vector.
        n_chunks: how many vectors to produce (6 for shift/scale/gate of attention and FFN).
    """

    def __init__(self, cond_dim: int, dim: int, n_chunks: int) -> None:
        super().__init__()
        self.n_chunks = n_chunks
        self.act = nn.SiLU()
        self.linear = nn.Linear(cond_dim, n_chunks * dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Zero the Linear so that all modulation outputs are exactly 0 at initialisation."""
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, cond: Tensor) -> tuple[Tensor, ...]:
        """Compute the modulation vectors.

        Args:
            cond: (B, C) condition vector.

        Returns:
            ``n_chunks`` tensors of shape (B, D), in the order the caller defines.
        """
        return self.linear(self.act(cond)).chunk(self.n_chunks, dim=-1)  # n_chunks x (B, D)
