"""TransFusion (Tian et al. 2024): an SE-Transformer ε-model on DCT coefficients.

"Conditions as tokens": the observation enters as one extra token.

ε-model (docs/design.md §9), for ``x_t`` (B, L, D), timestep ``t`` (B,) and condition (B, L, D)::

    c      = TimestepEmbedding(t) + Linear(L*D -> H)(flatten(cond))   # (B, H), one token
    tokens = cat[c, Linear(D -> H)(x_t)] + pos                         # (B, L+1, H), pos ~ randn
    eps    = Linear(H -> D)(SETransformer(tokens)[:, 1:])              # zero-init head, (B, L, D)

Without a condition (training-time dropout) the condition embedding, bias included, is left
out, as in the anchor's ``mod=None`` branch. The same architecture serves as the multi-step
teacher (DDIM 100), the one-step teacher of SwiftDiff's distillation (``one_step=True``) and a
baseline. Anchor sizes: AMASS depth 13, H36M 9, latent 512, 8 heads, FFN 1024, dropout 0.2.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from prediflow.models.nn.embeddings import TimestepEmbedding
from prediflow.models.nn.se_transformer import SETransformer
from prediflow.models.predictors.base import DiffusionPredictor


class TransFusionNet(nn.Module):
    """The TransFusion ε-model ``(x_t, t, cond, cond_mask) -> eps``.

    Args:
        dim: D = 3J features per coefficient.
        n_dct: L DCT coefficients.
        latent: H, the token size.
        depth: SE-Transformer blocks (odd).
        n_heads: attention heads.
        ff_dim: FFN hidden size.
        dropout: dropout probability.
        se_reduction: token-SE reduction ratio (21 tokens -> 5 hidden with 4).
    """

    def __init__(
        self,
        dim: int,
        n_dct: int = 20,
        latent: int = 512,
        depth: int = 13,
        n_heads: int = 8,
        ff_dim: int = 1024,
        dropout: float = 0.2,
        se_reduction: int = 4,
    ) -> None:
        super().__init__()
        self.dim = dim
        self.n_dct = n_dct
        self.time_embed = TimestepEmbedding(latent)
        self.cond_embed = nn.Linear(n_dct * dim, latent)
        self.joint_embed = nn.Linear(dim, latent)
        self.pos_embed = nn.Parameter(torch.randn(n_dct + 1, latent))
        self.transformer = SETransformer(
            n_dct + 1, latent, depth, n_heads, ff_dim, dropout, se_reduction
        )
        self.out = nn.Linear(latent, dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Zero-init the output head so the initial ε-prediction is 0 (anchor)."""
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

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
        tokens = torch.cat([emb[:, None], self.joint_embed(x_t)], dim=1)  # (B, L+1, H)
        h = self.transformer(tokens + self.pos_embed)  # (B, L+1, H)
        return self.out(h[:, 1:])  # (B, L, D)


class TransFusion(DiffusionPredictor):
    """TransFusion predictor: :class:`TransFusionNet` + cosine DDPM, DDIM + mask completion.

    ``sample`` runs ``ddim_steps`` DDIM steps, or one step at t* (the last timestep of a
    ``one_step_ddim_steps`` DDIM schedule, 981 for 50) when ``one_step=True`` (the distilled
    one-step teacher). ``loss`` is the epsilon loss (:meth:`DiffusionPredictor.loss`).

    Args:
        t_obs, t_pred, n_joints, n_dct: window sizes (see :class:`Predictor`).
        latent, depth, n_heads, ff_dim, dropout, se_reduction: see :class:`TransFusionNet`.
        noise_steps: diffusion steps (1000).
        ddim_steps: DDIM steps of ``sample`` (100).
        p_uncond: per-sample condition dropout in training (0.2 = 1 - mod_train).
        prediction: ``"eps"`` (the anchors), ``"v"`` or ``"x0"`` (see ``diffusion``).
        grid_frac: share of training timesteps on the DDIM grid (see ``GaussianDiffusion``).
        one_step: sample with the one-step formula instead of DDIM.
        one_step_ddim_steps: DDIM schedule whose last timestep is the one-step t*.
    """

    def __init__(
        self,
        t_obs: int,
        t_pred: int,
        n_joints: int,
        n_dct: int = 20,
        latent: int = 512,
        depth: int = 13,
        n_heads: int = 8,
        ff_dim: int = 1024,
        dropout: float = 0.2,
        se_reduction: int = 4,
        noise_steps: int = 1000,
        ddim_steps: int = 100,
        p_uncond: float = 0.2,
        data_scale: float = 1.0,
        prediction: str = "eps",
        grid_frac: float = 0.0,
        one_step: bool = False,
        one_step_ddim_steps: int = 50,
    ) -> None:
        net = TransFusionNet(
            3 * n_joints, n_dct, latent, depth, n_heads, ff_dim, dropout, se_reduction
        )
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
        self.one_step = one_step
        self.t_star = self.diffusion.last_timestep(one_step_ddim_steps)

    @torch.no_grad()
    def _sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """DDIM + mask completion, or one step when ``one_step``; (B, L, D) -> (B, N, L, D)."""
        if self.one_step:
            return self.sample_one_step(cond, n, generator)
        return super()._sample(cond, n, generator)

    def sample_one_step(
        self,
        cond: Tensor,
        n: int,
        generator: torch.Generator | None = None,
        x_T: Tensor | None = None,
        complete: bool = True,
    ) -> Tensor:
        """One-step estimate at t* (differentiable; see ``GaussianDiffusion.one_step_sample``).

        Returns:
            (B, N, L, D) coefficients, mask-completed unless ``complete=False``.
        """
        return self.diffusion.one_step_sample(
            self.net, cond, n, self.t_obs, self.n_frames, self.t_star, generator, x_T, complete
        )

    def sample_ddim(
        self,
        cond: Tensor,
        n: int,
        generator: torch.Generator | None = None,
        x_T: Tensor | None = None,
    ) -> Tensor:
        """DDIM sampling from a given start noise (differentiable unless the caller says not).

        Returns:
            (B, N, L, D) completed coefficients.
        """
        return self.diffusion.ddim_sample(
            self.net, cond, n, self.t_obs, self.n_frames, self.ddim_steps, generator, x_T
        )
