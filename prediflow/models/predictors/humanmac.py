"""HumanMAC (Chen et al. 2023): a transformer ε-model on DCT coefficients with stylisation blocks.

Differences from TransFusion (docs/design.md §9): no condition token, the condition enters every
sub-layer through a "StylizationBlock", and the U-skips are additive. For ``x_t`` (B, L, D)::

    emb = TimestepEmbedding(t) + Linear(L*D -> H)(flatten(cond))         # (B, H)
    h   = Linear(D -> H)(x_t) + pos                                       # (B, L, H), randn pos
    block(h):  h = h + Style(Attn(LN(h)), emb)                            # pre-LN attention
               h = h + Style(FFN(h), emb)                                 # FFN without pre-norm
    Style(y, emb) = Linear0(Dropout(SiLU(LN(y) * (1 + scale) + shift)))  # (scale, shift) from
                                                                          # Linear(SiLU(emb))
    eps = Linear0(H -> D)(h)                                              # on all L tokens

``Linear0`` is zero-initialised (the style output, the FFN's second Linear and the head). Unlike
DiT's adaLN-Zero, the modulation acts on the sub-layer *output* and has no gate. U-skips: the
first ``depth // 2`` blocks push their input, the last ``depth // 2`` add the popped tensor to
their output (an odd middle block has no skip). Anchor sizes (H36M): depth 8, latent 512,
8 heads, FFN 1024, dropout 0.2.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from prediflow.models.nn.adaln import modulate
from prediflow.models.nn.embeddings import TimestepEmbedding
from prediflow.models.nn.se_transformer import SelfAttention
from prediflow.models.predictors.base import DiffusionPredictor


class StylizationBlock(nn.Module):
    """Post-sub-layer modulation ``Linear0(Dropout(SiLU(modulate(LN(y), shift, scale))))``.

    Args:
        latent: H, the token size.
        emb_dim: size of the conditioning vector.
        dropout: dropout probability.
    """

    def __init__(self, latent: int, emb_dim: int, dropout: float) -> None:
        super().__init__()
        self.emb_layers = nn.Sequential(nn.SiLU(), nn.Linear(emb_dim, 2 * latent))
        self.norm = nn.LayerNorm(latent)
        self.out_layers = nn.Sequential(nn.SiLU(), nn.Dropout(dropout), nn.Linear(latent, latent))

    def forward(self, y: Tensor, emb: Tensor) -> Tensor:
        """Modulate a sub-layer output ``y`` (B, T, H) by ``emb`` (B, E) -> (B, T, H)."""
        scale, shift = self.emb_layers(emb).chunk(2, dim=-1)  # 2 x (B, H)
        return self.out_layers(modulate(self.norm(y), shift, scale))


class HumanMACBlock(nn.Module):
    """Self-attention and FFN sub-layers, each followed by a :class:`StylizationBlock`.

    Args:
        latent: H, the token size.
        n_heads: attention heads.
        ff_dim: FFN hidden size.
        dropout: dropout probability.
    """

    def __init__(self, latent: int, n_heads: int, ff_dim: int, dropout: float) -> None:
        super().__init__()
        self.norm_attn = nn.LayerNorm(latent)  # one LN shared by q, k and v
        self.attn = SelfAttention(latent, n_heads, dropout)
        self.style_attn = StylizationBlock(latent, latent, dropout)
        self.ff = nn.Sequential(
            nn.Linear(latent, ff_dim), nn.GELU(), nn.Dropout(dropout), nn.Linear(ff_dim, latent)
        )
        self.style_ff = StylizationBlock(latent, latent, dropout)

    def forward(self, h: Tensor, emb: Tensor) -> Tensor:
        """(B, T, H) tokens, (B, H) conditioning -> (B, T, H)."""
        h = h + self.style_attn(self.attn(self.norm_attn(h)), emb)
        return h + self.style_ff(self.ff(h), emb)


class HumanMACNet(nn.Module):
    """The HumanMAC ε-model ``(x_t, t, cond, cond_mask) -> eps``.

    Args:
        dim: D = 3J.
        n_dct: L DCT coefficients.
        latent: H, the token size.
        depth: number of blocks.
        n_heads: attention heads.
        ff_dim: FFN hidden size.
        dropout: dropout probability.
    """

    def __init__(
        self,
        dim: int,
        n_dct: int = 20,
        latent: int = 512,
        depth: int = 8,
        n_heads: int = 8,
        ff_dim: int = 1024,
        dropout: float = 0.2,
    ) -> None:
        super().__init__()
        self.dim = dim
        self.n_dct = n_dct
        self.time_embed = TimestepEmbedding(latent)
        self.cond_embed = nn.Linear(n_dct * dim, latent)
        self.joint_embed = nn.Linear(dim, latent)
        self.pos_embed = nn.Parameter(torch.randn(n_dct, latent))
        self.blocks = nn.ModuleList(
            HumanMACBlock(latent, n_heads, ff_dim, dropout) for _ in range(depth)
        )
        self.out = nn.Linear(latent, dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Zero-init every stylisation output, every FFN output and the head (anchor)."""
        zero = [self.out]
        for blk in self.blocks:
            zero += [blk.style_attn.out_layers[-1], blk.style_ff.out_layers[-1], blk.ff[-1]]
        for lin in zero:
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(
        self,
        x_t: Tensor,
        t: Tensor,
        cond: Tensor | None = None,
        cond_mask: Tensor | None = None,
    ) -> Tensor:
        """Predict the noise.

        Args:
            x_t: (B, L, D) noisy coefficients.
            t: (B,) integer timesteps.
            cond: (B, L, D) DCT of the padded observation, or None.
            cond_mask: (B,) bool, False where the condition is dropped (None: keep all).

        Returns:
            (B, L, D) predicted noise.
        """
        emb = self.time_embed(t)  # (B, H)
        if cond is not None:
            c = self.cond_embed(cond.flatten(1))  # (B, L*D) -> (B, H)
            if cond_mask is not None:
                c = c * cond_mask[:, None].to(c.dtype)
            emb = emb + c
        h = self.joint_embed(x_t) + self.pos_embed  # (B, L, H)
        half, depth = len(self.blocks) // 2, len(self.blocks)
        skips = []
        for i, blk in enumerate(self.blocks):
            if i < half:
                skips.append(h)
                h = blk(h, emb)
            elif i >= depth - half:
                h = blk(h, emb) + skips.pop()
            else:  # middle block of an odd depth
                h = blk(h, emb)
        return self.out(h)  # (B, L, D)


class HumanMAC(DiffusionPredictor):
    """HumanMAC predictor: :class:`HumanMACNet` + cosine DDPM, DDIM + mask completion.

    Args:
        t_obs, t_pred, n_joints, n_dct: window sizes (see :class:`Predictor`).
        latent, depth, n_heads, ff_dim, dropout: see :class:`HumanMACNet`.
        noise_steps: diffusion steps (1000).
        ddim_steps: DDIM steps of ``sample`` (100).
        p_uncond: per-sample condition dropout in training (0.2 = 1 - mod_train).
        prediction: ``"eps"`` (the anchors), ``"v"`` or ``"x0"`` (see ``diffusion``).
        grid_frac: share of training timesteps on the DDIM grid (see ``GaussianDiffusion``).
    """

    def __init__(
        self,
        t_obs: int,
        t_pred: int,
        n_joints: int,
        n_dct: int = 20,
        latent: int = 512,
        depth: int = 8,
        n_heads: int = 8,
        ff_dim: int = 1024,
        dropout: float = 0.2,
        noise_steps: int = 1000,
        ddim_steps: int = 100,
        p_uncond: float = 0.2,
        data_scale: float = 1.0,
        prediction: str = "eps",
        grid_frac: float = 0.0,
    ) -> None:
        net = HumanMACNet(3 * n_joints, n_dct, latent, depth, n_heads, ff_dim, dropout)
        super().__init__(
            net,
            t_obs,
            t_pred,
            n_joints,
            n_dct,
            noise_steps,
            ddim_steps,
            p_uncond,
            data_scale,
            prediction,
            grid_frac,
        )
