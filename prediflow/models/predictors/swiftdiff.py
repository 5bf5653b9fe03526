"""SwiftDiff (Tian et al. 2024): a one-step MLP-Mixer student distilled from TransFusion.

ε-model ``MotionMLP`` (docs/design.md §8), for noise ``x_T`` (B, L, D) and condition (B, L, D)::

    tokens = cat[Linear(L*D -> H)(flatten(cond)), Linear(D -> H)(x_T)]      # (B, L+1, H)
    depth x MixerBlock:
        x = x + SE(TokenMLP(LN(x)))      # MLP over the token axis (L+1 -> L+1 -> L+1)
        x = x + SE(ChannelMLP(LN(x)))    # MLP over channels (H -> H -> H), the SAME SE layer
    eps = Linear(H -> D)(x[:, 1:])       # zero-init head

There is no timestep and no positional embedding (the anchor ignores ``t``). Sampling
(docs/design.md §8): ``x_T ~ N(0, I)``, ``x0 = (x_T - sqrt(1 - ah*) eps) / sqrt(ah*)`` at
t* = the last timestep of a ``ddim_steps`` DDIM schedule (981 for 50, 951 for 20), then mask
completion with ``prev_t = 0``. Anchor sizes: AMASS depth 16, latent 896 (~27 M parameters);
H36M 12 x 768; dropout 0.2.

Training. The public code is inference-only; ``loss`` trains directly on data
(``distill.direct_loss``, mode ``loss_mode``), which learns the conditional mean and gives little
diversity. The paper's two-stage distillation is in :mod:`prediflow.models.predictors.distill`.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from prediflow.models.nn.se_transformer import TokenSE
from prediflow.models.predictors.base import Predictor
from prediflow.models.predictors.diffusion import GaussianDiffusion
from prediflow.models.predictors.distill import direct_loss


class FeedForward(nn.Sequential):
    """``Linear -> GELU -> Dropout -> Linear -> Dropout`` with equal in/hidden/out size."""

    def __init__(self, size: int, dropout: float) -> None:
        super().__init__(
            nn.Linear(size, size),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(size, size),
            nn.Dropout(dropout),
        )


class MixerBlock(nn.Module):
    """Token-mixing then channel-mixing MLP, each re-weighted by one shared token SE.

    Args:
        n_tokens: T = L + 1 tokens.
        latent: H channels.
        dropout: dropout inside both MLPs.
        se_reduction: token-SE reduction ratio.
    """

    def __init__(self, n_tokens: int, latent: int, dropout: float, se_reduction: int) -> None:
        super().__init__()
        self.norm_token = nn.LayerNorm(latent)
        self.token_mlp = FeedForward(n_tokens, dropout)
        self.norm_channel = nn.LayerNorm(latent)
        self.channel_mlp = FeedForward(latent, dropout)
        self.se = TokenSE(n_tokens, se_reduction)  # shared by both sub-layers (anchor)

    def forward(self, x: Tensor) -> Tensor:
        """(B, T, H) -> (B, T, H)."""
        y = self.token_mlp(self.norm_token(x).transpose(1, 2)).transpose(1, 2)  # mix over T
        x = x + self.se(y)
        return x + self.se(self.channel_mlp(self.norm_channel(x)))


class MotionMLP(nn.Module):
    """SwiftDiff's ε-model ``(x_T, t, cond, cond_mask) -> eps``; ``t`` is ignored.

    Args:
        dim: D = 3J.
        n_dct: L DCT coefficients.
        latent: H channels.
        depth: number of mixer blocks.
        dropout: dropout probability.
        se_reduction: token-SE reduction ratio.
        eps_skip: predict ``eps = x_T - f(x_T, c)`` (default False: the anchor's ``eps = f``).
    """

    def __init__(
        self,
        dim: int,
        n_dct: int = 20,
        latent: int = 896,
        depth: int = 16,
        dropout: float = 0.2,
        se_reduction: int = 4,
        eps_skip: bool = False,
    ) -> None:
        super().__init__()
        self.eps_skip = eps_skip
        self.dim = dim
        self.n_dct = n_dct
        self.latent = latent
        self.cond_embed = nn.Linear(n_dct * dim, latent)
        self.joint_embed = nn.Linear(dim, latent)
        self.blocks = nn.ModuleList(
            MixerBlock(n_dct + 1, latent, dropout, se_reduction) for _ in range(depth)
        )
        self.out = nn.Linear(latent, dim)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """Zero-init the output head (anchor)."""
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(
        self,
        x_t: Tensor,
        t: Tensor | None = None,
        cond: Tensor | None = None,
        cond_mask: Tensor | None = None,
    ) -> Tensor:
        """Predict the noise.

        Args:
            x_t: (B, L, D) noise (or noisy coefficients).
            t: ignored (kept for the ε-model interface).
            cond: (B, L, D) DCT of the padded observation; None gives a zero condition token.
            cond_mask: (B,) bool, False where the condition is dropped.

        Returns:
            (B, L, D) predicted noise.
        """
        B = x_t.shape[0]
        if cond is None:
            c = x_t.new_zeros(B, self.latent)
        else:
            c = self.cond_embed(cond.flatten(1))  # (B, L*D) -> (B, H)
            if cond_mask is not None:
                c = c * cond_mask[:, None].to(c.dtype)
        x = torch.cat([c[:, None], self.joint_embed(x_t)], dim=1)  # (B, L+1, H)
        for block in self.blocks:
            x = block(x)
        out = self.out(x[:, 1:])  # (B, L, D)
        # eps = x_T - f: an untrained net then gives x0 ~ 0 instead of x0 = x_T / sqrt(ah*)
        # (35.7 x the noise at t* = 981), so the student learns at the scale of the data.
        return x_t - out if self.eps_skip else out


class SwiftDiff(Predictor):
    """One-step SwiftDiff predictor (:class:`MotionMLP` + the cosine schedule's t* formula).

    Args:
        t_obs, t_pred, n_joints, n_dct: window sizes (see :class:`Predictor`).
        latent, depth, dropout, se_reduction: see :class:`MotionMLP`.
        noise_steps: diffusion steps of the schedule (1000).
        ddim_steps: DDIM schedule whose last timestep is t* (50 -> 981, AMASS setting).
        loss_mode: ``"x0"`` or ``"eps"``, the direct data loss of ``loss`` (see
            ``distill.direct_loss``).
        eps_skip: see :class:`MotionMLP`; the one-step formula at inference is unchanged.
    """

    def __init__(
        self,
        t_obs: int,
        t_pred: int,
        n_joints: int,
        n_dct: int = 20,
        data_scale: float = 1.0,
        latent: int = 896,
        depth: int = 16,
        dropout: float = 0.2,
        se_reduction: int = 4,
        noise_steps: int = 1000,
        ddim_steps: int = 50,
        loss_mode: str = "x0",
        eps_skip: bool = False,
    ) -> None:
        super().__init__(t_obs, t_pred, n_joints, n_dct, data_scale)
        if loss_mode not in {"x0", "eps"}:
            raise ValueError(f"loss_mode must be 'x0' or 'eps', got {loss_mode!r}")
        self.net = MotionMLP(3 * n_joints, n_dct, latent, depth, dropout, se_reduction, eps_skip)
        self.diffusion = GaussianDiffusion(noise_steps, ddim_steps)
        self.t_star = self.diffusion.last_timestep(ddim_steps)
        self.loss_mode = loss_mode

    def sample_one_step(
        self,
        cond: Tensor,
        n: int,
        generator: torch.Generator | None = None,
        x_T: Tensor | None = None,
        complete: bool = True,
    ) -> Tensor:
        """One-step estimate at t* (differentiable); (B, L, D) -> (B, N, L, D)."""
        return self.diffusion.one_step_sample(
            self.net, cond, n, self.t_obs, self.n_frames, self.t_star, generator, x_T, complete
        )

    @torch.no_grad()
    def _sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """One step + mask completion with ``prev_t = 0``; see :meth:`Predictor.sample`."""
        return self.sample_one_step(cond, n, generator)

    def loss(self, x_full: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Direct data loss (``distill.direct_loss`` with ``self.loss_mode``)."""
        x0, cond = self.split_window(x_full)
        return direct_loss(self, x0, cond, self.loss_mode, generator)
