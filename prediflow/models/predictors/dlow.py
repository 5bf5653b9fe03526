"""DLow (Yuan & Kitani 2020): a GRU motion VAE and a diversifying latent mapping, time domain.

``MotionVAE`` (docs/design.md §10), for history ``x`` (B, T_o, D) and future ``y`` (B, T_p, D)::

    h_x = GRU_x(x)[-1], h_y = GRU_y(y)[-1]                        # (B, R) last hidden states
    mu, logvar = heads(MLP_tanh(cat[h_x, h_y]))                    # (B, nz)
    decoder: h_0 = MLP_tanh(h_x); for k in 1..T_p:
        h_k = GRUCell(cat[h_x, z, y_{k-1}], h_{k-1}); y_k = Linear(MLP_tanh(h_k))
    with y_0 = the last observed frame (absolute poses, not residuals).
    loss = sum (y_hat - y)^2 + lambda_v sum (x_last - y_hat_1)^2 + beta KL(q || N(0, I)), / B

``DLowMapping`` (``NFDiag``): ``(a_k, b_k) = heads(MLP_tanh(GRU(x)[-1]))`` for k = 1..nk and
``z_k = a_k * eps + b_k`` with one ``eps ~ N(0, I)`` per observation shared by its nk codes. Its
loss (VAE frozen) is ``lambda_kl KL(N(b, a^2) || N(0, I)) + lambda_j mean_{i<j} exp(-|Y_i -
Y_j|^2 / d_scale) + lambda_recon min_k |Y_k - Y|^2``.

Deviations from the anchor, all deliberate: float32 (the anchor runs in float64), batch-first
tensors (the anchor is sequence-first), and the history the networks see is the **low-passed
padded observation** ``idct(cond)[:T_o]``, in training and at sampling. That keeps the common
``sample(cond, n)`` interface exact (the raw history is not recoverable from L coefficients) and
trains the model on the same input it is sampled with; the cost is that DLow sees a smoothed
history (20 of 150 coefficients). Hydra lists are accepted wherever tuples are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from prediflow.models.predictors.base import Predictor


def pairwise_sq_dists(x: Tensor) -> Tensor:
    """Squared Euclidean distances between the rows of each batch: (B, K, F) -> (B, K, K).

    Uses ``|a|^2 + |b|^2 - 2 a.b`` (clamped at 0), so memory is O(B K^2) instead of the
    O(B K^2 F) of differencing every pair (DLow's 50 codes x 8640 features x batch 256 would
    need ~11 GB that way).
    """
    sq = x.pow(2).sum(-1)  # (B, K)
    gram = x @ x.transpose(-1, -2)  # (B, K, K)
    return (sq[:, :, None] + sq[:, None, :] - 2.0 * gram).clamp_min(0.0)


def tanh_mlp(in_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """``Linear -> Tanh`` for every hidden size (DLow's MLP); empty ``hidden`` is the identity."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.Tanh()]
        in_dim = h
    return nn.Sequential(*layers)


class MotionVAE(nn.Module):
    """DLow's conditional GRU VAE over future poses.

    Args:
        dim: D = 3J.
        t_pred: T_p, frames decoded.
        nz: latent size.
        rnn_dim: R, GRU hidden size.
        enc_hidden: encoder MLP sizes.
        dec_hidden: decoder MLP sizes (also the initial-state MLP, which ends with R).
    """

    def __init__(
        self,
        dim: int,
        t_pred: int,
        nz: int = 128,
        rnn_dim: int = 128,
        enc_hidden: Sequence[int] = (300, 200),
        dec_hidden: Sequence[int] = (300, 200),
    ) -> None:
        super().__init__()
        self.dim, self.t_pred, self.nz = dim, t_pred, nz
        enc_hidden, dec_hidden = tuple(enc_hidden), tuple(dec_hidden)
        self.x_rnn = nn.GRU(dim, rnn_dim, batch_first=True)
        self.e_rnn = nn.GRU(dim, rnn_dim, batch_first=True)
        self.e_mlp = tanh_mlp(2 * rnn_dim, enc_hidden)
        self.e_mu = nn.Linear(enc_hidden[-1], nz)
        self.e_logvar = nn.Linear(enc_hidden[-1], nz)
        self.drnn_mlp = tanh_mlp(rnn_dim, (*dec_hidden, rnn_dim))
        self.d_rnn = nn.GRUCell(rnn_dim + nz + dim, rnn_dim)
        self.d_mlp = tanh_mlp(rnn_dim, dec_hidden)
        self.d_out = nn.Linear(dec_hidden[-1], dim)

    def encode_history(self, x: Tensor) -> Tensor:
        """(B, T_o, D) history -> (B, R) last GRU hidden state."""
        return self.x_rnn(x)[1][-1]

    def encode(self, h_x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
        """History code (B, R) and future (B, T_p, D) -> ``(mu, logvar)``, each (B, nz)."""
        h = self.e_mlp(torch.cat([h_x, self.e_rnn(y)[1][-1]], dim=-1))  # (B, enc_hidden[-1])
        return self.e_mu(h), self.e_logvar(h)

    def decode(self, h_x: Tensor, z: Tensor, last_pose: Tensor) -> Tensor:
        """Autoregressively decode T_p poses.

        Args:
            h_x: (B', R) history codes.
            z: (B', nz) latent codes.
            last_pose: (B', D) last observed frame (the first "previous pose").

        Returns:
            (B', T_p, D) future poses.
        """
        h = self.drnn_mlp(h_x)  # (B', R)
        y_prev, out = last_pose, []
        for _ in range(self.t_pred):
            h = self.d_rnn(torch.cat([h_x, z, y_prev], dim=-1), h)  # (B', R)
            y_prev = self.d_out(self.d_mlp(h))  # (B', D)
            out.append(y_prev)
        return torch.stack(out, dim=1)  # (B', T_p, D)

    def vae_loss(
        self,
        x: Tensor,
        y: Tensor,
        beta: float = 0.1,
        lambda_v: float = 1000.0,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """DLow's VAE loss (sums over frames and dims, divided by the batch size).

        Args:
            x: (B, T_o, D) history.
            y: (B, T_p, D) ground-truth future.
            beta: KL weight.
            lambda_v: weight of the continuity term between ``x[:, -1]`` and the first frame.
            generator: optional RNG for the reparameterisation noise.

        Returns:
            Scalar loss.
        """
        B = x.shape[0]
        h_x = self.encode_history(x)
        mu, logvar = self.encode(h_x, y)
        noise = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        z = mu + (0.5 * logvar).exp() * noise  # reparameterisation
        y_hat = self.decode(h_x, z, x[:, -1])  # (B, T_p, D)
        mse = (y_hat - y).pow(2).sum()
        mse_v = (x[:, -1] - y_hat[:, 0]).pow(2).sum()
        kld = 0.5 * (mu.pow(2) + logvar.exp() - logvar - 1).sum()
        return (mse + lambda_v * mse_v + beta * kld) / B


class DLowMapping(nn.Module):
    """DLow's ``NFDiag``: history -> nk diagonal affine maps ``z_k = a_k * eps + b_k``.

    Args:
        dim: D = 3J.
        nz: latent size of the VAE.
        nk: number of codes per observation.
        rnn_dim: GRU hidden size.
        hidden: MLP sizes.
    """

    def __init__(
        self,
        dim: int,
        nz: int = 128,
        nk: int = 50,
        rnn_dim: int = 128,
        hidden: Sequence[int] = (1024, 512),
    ) -> None:
        super().__init__()
        hidden = tuple(hidden)
        self.nz, self.nk = nz, nk
        self.x_rnn = nn.GRU(dim, rnn_dim, batch_first=True)
        self.mlp = tanh_mlp(rnn_dim, hidden)
        self.head_a = nn.Linear(hidden[-1], nz * nk)
        self.head_b = nn.Linear(hidden[-1], nz * nk)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(B, T_o, D) history -> ``(a, b)``, each (B, nk, nz)."""
        h = self.mlp(self.x_rnn(x)[1][-1])  # (B, hidden[-1])
        shape = (x.shape[0], self.nk, self.nz)
        return self.head_a(h).view(shape), self.head_b(h).view(shape)


class DLow(Predictor):
    """DLow as a coarse predictor: the VAE (``stage="vae"``) or VAE + mapping (``"dlow"``).

    Training is two-stage, as in the anchor: ``loss`` is :meth:`MotionVAE.vae_loss` in stage
    ``"vae"`` and the DLow loss with the VAE frozen in stage ``"dlow"`` (``set_stage``). ``sample``
    decodes prior codes ``z ~ N(0, I)`` in stage ``"vae"`` and mapped codes in stage ``"dlow"``.
    The mapping has ``nk`` heads; a request for ``n != nk`` samples draws
    ``ceil(n / nk)`` independent ``eps`` rounds and keeps the first ``n`` codes (so for
    ``n < nk`` only the first ``n`` heads are used; train with ``nk = n``).

    Args:
        t_obs, t_pred, n_joints, n_dct: window sizes (see :class:`Predictor`).
        nk: codes per observation of the mapping (50 in the anchor).
        nz: VAE latent size.
        rnn_dim: GRU hidden size (VAE and mapping).
        enc_hidden, dec_hidden: VAE MLP sizes.
        map_hidden: mapping MLP sizes.
        beta, lambda_v: VAE loss weights (H36M 0.1, 1000).
        lambda_kl, lambda_j, d_scale, lambda_recon: DLow loss weights (H36M 1, 25, 100, 2).
        stage: ``"vae"`` or ``"dlow"``.
    """

    def __init__(
        self,
        t_obs: int,
        t_pred: int,
        n_joints: int,
        n_dct: int = 20,
        data_scale: float = 1.0,
        nk: int = 50,
        nz: int = 128,
        rnn_dim: int = 128,
        enc_hidden: Sequence[int] = (300, 200),
        dec_hidden: Sequence[int] = (300, 200),
        map_hidden: Sequence[int] = (1024, 512),
        beta: float = 0.1,
        lambda_v: float = 1000.0,
        lambda_kl: float = 1.0,
        lambda_j: float = 25.0,
        d_scale: float = 100.0,
        lambda_recon: float = 2.0,
        stage: str = "vae",
    ) -> None:
        super().__init__(t_obs, t_pred, n_joints, n_dct, data_scale)
        self.vae = MotionVAE(self.dim, t_pred, nz, rnn_dim, enc_hidden, dec_hidden)
        self.mapping = DLowMapping(self.dim, nz, nk, rnn_dim, map_hidden)
        self.nk, self.nz = nk, nz
        self.beta, self.lambda_v = beta, lambda_v
        self.lambda_kl, self.lambda_j = lambda_kl, lambda_j
        self.d_scale, self.lambda_recon = d_scale, lambda_recon
        self.set_stage(stage)

    def set_stage(self, stage: str) -> None:
        """Switch the training stage; ``"dlow"`` freezes the VAE (no gradients, eval mode)."""
        if stage not in {"vae", "dlow"}:
            raise ValueError(f"stage must be 'vae' or 'dlow', got {stage!r}")
        self.stage = stage
        self.vae.requires_grad_(stage == "vae")
        self.mapping.requires_grad_(stage == "dlow")
        self.train(self.training)

    def train(self, mode: bool = True) -> DLow:
        """Set the mode; in stage ``"dlow"`` the frozen VAE stays in eval mode."""
        super().train(mode)
        if self.stage == "dlow":
            self.vae.eval()
        return self

    def history(self, cond: Tensor) -> Tensor:
        """The low-passed history the networks see: (B, L, D) -> (B, T_o, D)."""
        return self.to_time(cond)[:, : self.t_obs]

    def codes(self, hist: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """Latent codes for ``n`` samples per observation: (B, T_o, D) -> (B, N, nz)."""
        B = hist.shape[0]
        kw = {"generator": generator, "device": hist.device, "dtype": hist.dtype}
        if self.stage == "vae":
            return torch.randn((B, n, self.nz), **kw)  # the VAE prior
        a, b = self.mapping(hist)  # (B, nk, nz) each
        rounds = math.ceil(n / self.nk)
        eps = torch.randn((B, rounds, 1, self.nz), **kw)  # one eps per observation and round
        z = a[:, None] * eps + b[:, None]  # (B, rounds, nk, nz)
        return z.flatten(1, 2)[:, :n]  # (B, N, nz)

    def decode(self, hist: Tensor, z: Tensor) -> Tensor:
        """Decode codes (B, N, nz) for histories (B, T_o, D) -> futures (B, N, T_p, D)."""
        B, N, _ = z.shape
        h_x = self.vae.encode_history(hist)  # (B, R)
        h_x = h_x[:, None].expand(B, N, h_x.shape[-1]).reshape(B * N, -1)  # (B*N, R)
        last = hist[:, -1:].expand(B, N, self.dim).reshape(B * N, self.dim)  # (B*N, D)
        return self.vae.decode(h_x, z.reshape(B * N, -1), last).view(B, N, self.t_pred, -1)

    @torch.no_grad()
    def _sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """Decode N codes and return the full-window DCT; see :meth:`Predictor.sample`.

        The history of the window is the low-passed padded observation, the future the decoded
        frames; this is mask completion (``complete_history``) applied to the full-resolution
        decoded window, without noise.
        """
        hist = self.history(cond)  # (B, T_o, D)
        future = self.decode(hist, self.codes(hist, n, generator))  # (B, N, T_p, D)
        B, N = future.shape[:2]
        window = torch.cat([hist[:, None].expand(B, N, *hist.shape[1:]), future], dim=2)
        return self.to_dct(window)  # (B, N, L, D)

    def loss(self, x_full: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """VAE loss (stage ``"vae"``) or DLow loss (stage ``"dlow"``) on (B, T, D) windows."""
        x_c, cond = self.center_window(x_full)
        hist, y = self.history(cond), x_c[:, self.t_obs :]  # (B, T_o, D), (B, T_p, D)
        if self.stage == "vae":
            return self.vae.vae_loss(hist, y, self.beta, self.lambda_v, generator)
        return self.dlow_loss(hist, y, generator)

    def dlow_loss(
        self, hist: Tensor, y: Tensor, generator: torch.Generator | None = None
    ) -> Tensor:
        """The DLow mapping loss for histories (B, T_o, D) and futures (B, T_p, D).

        Returns:
            Scalar ``lambda_kl * KL + lambda_j * diversity + lambda_recon * best-of-nk``.
        """
        a, b = self.mapping(hist)  # (B, nk, nz)
        eps = torch.randn(
            (hist.shape[0], 1, self.nz), generator=generator, device=hist.device, dtype=hist.dtype
        )
        y_gen = self.decode(hist, a * eps + b).flatten(2)  # (B, nk, T_p*D)
        var = a.pow(2)
        kl = -0.5 * (1 + var.clamp_min(1e-12).log() - b.pow(2) - var).sum(-1).mean()
        diversity = kl.new_zeros(())
        if self.nk > 1:  # no pairs for a single code
            i, j = torch.triu_indices(self.nk, self.nk, offset=1, device=hist.device)
            dist2 = pairwise_sq_dists(y_gen)[:, i, j]  # (B, nk(nk-1)/2)
            diversity = (-dist2 / self.d_scale).exp().mean()
        recon = (y_gen - y.flatten(1)[:, None]).pow(2).sum(-1).min(dim=1).values.mean()
        return self.lambda_kl * kl + self.lambda_j * diversity + self.lambda_recon * recon
