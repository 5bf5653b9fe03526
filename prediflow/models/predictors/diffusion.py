"""Cosine-schedule DDPM training and DDIM sampling with mask completion (TransFusion lineage).

Schedule (Nichol & Dhariwal 2021, Eq. 17): ``f(t) = cos(((t / T) + s) / (1 + s) * pi / 2)^2``,
``alpha_hat(t) = f(t + 1) / f(0)`` realised through ``beta_t = min(1 - f(t+1) / f(t), 0.999)``
and ``alpha_hat = cumprod(1 - beta)`` with ``s = 0.008`` and ``T = 1000`` (docs/design.md §5;
``alpha_hat[0] = 0.999959``, ``alpha_hat[981] = 7.87e-4``).

Forward process: ``x_t = sqrt(ah_t) x_0 + sqrt(1 - ah_t) eps`` (Ho et al. 2020, Eq. 4), trained
with timesteps uniform in ``[1, T - 1]``. The network predicts either

* ``"eps"`` (the anchors): the noise, so ``x_0 = (x_t - sqrt(1 - ah_t) eps) / sqrt(ah_t)``; the
  loss weighs an error in ``x_0`` by the signal-to-noise ratio ``ah / (1 - ah)``, which is
  ~0.006 at the first step of 20-step DDIM (t = 951), so the high-noise steps that set a
  sample's overall motion are learned last; or
* ``"v"`` (Salimans & Ho 2022, §4): ``v = sqrt(ah_t) eps - sqrt(1 - ah_t) x_0``, so
  ``x_0 = sqrt(ah_t) x_t - sqrt(1 - ah_t) v`` and ``eps = sqrt(1 - ah_t) x_t + sqrt(ah_t) v``;
  the loss weighs the ``x_0`` error by ``1 + SNR``, never below 1; or
* ``"x0"`` (as MDM, Tevet et al. 2023, §3): the clean data itself, so
  ``eps = (x_t - sqrt(ah_t) x_0) / sqrt(1 - ah_t)``; the loss weighs every step's ``x_0`` error
  by 1, so the high-noise steps, where ``x_0`` is the conditional mean of the data, get as much
  of the gradient as the nearly clean ones.

Either way the sampler works from the implied ``(x_0, eps)`` pair, so DDIM and mask completion
are the same code.

DDIM (Song et al. 2021, Eq. 12, eta = 0) runs on the anchor's sub-sequence
``range(0, T, T // steps) + 1`` with the previous-step sequence shifted by a leading 0, e.g.
100 steps -> ``t in {1, 11, ..., 991}``. After **every** step the sample is "mask-completed": the
DCT of the padded observation is noised to the previous step's level, both are taken to the time
domain with the truncated inverse DCT, history frames come from the noised observation and future
frames from the sample, and the mix is transformed back (``complete_history``).

Model interface used throughout: ``model(x_t (B, L, D), t (B,) long, cond (B, L, D) | None,
cond_mask (B,) bool | None) -> eps, v or x0 (B, L, D)``; ``cond_mask[b] = False`` means "no
condition for sample b" (the model behaves as if ``cond`` were None for that row).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from prediflow.ops.dct import dct_matrix

Denoiser = Callable[[Tensor, Tensor, Tensor | None, Tensor | None], Tensor]
PREDICTIONS = ("eps", "v", "x0")


def cosine_alpha_hat(noise_steps: int = 1000, s: float = 0.008, max_beta: float = 0.999) -> Tensor:
    """Cumulative signal fraction ``alpha_hat`` of the clipped cosine schedule.

    Args:
        noise_steps: T, the number of diffusion steps.
        s: small offset that keeps ``beta_0`` away from 0.
        max_beta: upper clip of every ``beta_t`` (avoids a singular last step).

    Returns:
        (T,) float64 ``alpha_hat``, decreasing from ~1 to ~0.
    """
    x = torch.linspace(0, noise_steps, noise_steps + 1, dtype=torch.float64)
    f = torch.cos(((x / noise_steps) + s) / (1 + s) * math.pi * 0.5) ** 2  # (T + 1,)
    betas = (1 - f[1:] / f[:-1]).clamp(0, max_beta)  # (T,)
    return torch.cumprod(1 - betas, dim=0)


def ddim_timesteps(noise_steps: int, ddim_steps: int) -> tuple[list[int], list[int]]:
    """DDIM timestep and previous-timestep sequences of the anchor code (docs/design.md §5).

    Args:
        noise_steps: T (1000).
        ddim_steps: number of DDIM steps (must divide into ``T``: 100, 50, 20, ...).

    Returns:
        ``(seq, prev)`` in increasing order; sampling walks them backwards. For 100 steps
        ``seq = [1, 11, ..., 991]`` and ``prev = [0, 1, 11, ..., 981]``.
    """
    # The anchor's ``range(0, T, T // steps) + 1`` has exactly ``steps`` entries only when
    # ``steps`` divides T, and its last entry is T (out of range) when ``steps == T``.
    if not 1 <= ddim_steps < noise_steps or noise_steps % ddim_steps:
        raise ValueError(
            f"ddim_steps must divide noise_steps = {noise_steps} and be smaller than it "
            f"(e.g. 20, 50, 100), got {ddim_steps}"
        )
    seq = [t + 1 for t in range(0, noise_steps, noise_steps // ddim_steps)]
    return seq, [0, *seq[:-1]]


def complete_history(sample_dct: Tensor, obs_dct: Tensor, t_obs: int, n_frames: int) -> Tensor:
    """Replace the history frames of a DCT sample by those of the (noised) observation.

    ``idct`` both to ``n_frames`` frames (truncated inverse), take frames ``< t_obs`` from the
    observation and the rest from the sample, and DCT back to the same number of coefficients.

    Args:
        sample_dct: (..., L, D) sample coefficients.
        obs_dct: (..., L, D) coefficients of the padded observation (broadcastable to
            ``sample_dct``).
        t_obs: T_o, the number of history frames.
        n_frames: T, the window length the coefficients describe.

    Returns:
        (..., L, D) completed coefficients.
    """
    L = sample_dct.shape[-2]
    mat = dct_matrix(n_frames, L, dtype=sample_dct.dtype, device=sample_dct.device)  # (L, T)
    sample_time = mat.T @ sample_dct  # (..., T, D)
    obs_time = mat.T @ obs_dct  # (..., T, D)
    is_hist = torch.arange(n_frames, device=sample_dct.device)[:, None] < t_obs  # (T, 1)
    return mat @ torch.where(is_hist, obs_time, sample_time)  # (..., L, D)


def history_projector(
    n_dct: int,
    t_obs: int,
    n_frames: int,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """Matrix ``P = D_L M_h D_L^T`` such that ``complete_history(x, o) == x + P @ (o - x)``.

    Mask completion is linear: with ``M_h`` the diagonal history mask and ``D_L D_L^T = I`` it is
    ``D_L (M_h D_L^T o + (I - M_h) D_L^T x) = x + P (o - x)``. Samplers use this (L, L) form so
    each step costs an (L, L) product instead of two trips to T frames.

    Returns:
        (L, L) projector.
    """
    mat = dct_matrix(n_frames, n_dct, dtype=torch.float64, device=device)  # (L, T)
    proj = mat[:, :t_obs] @ mat[:, :t_obs].T  # (L, L)
    return proj.to(dtype)


class GaussianDiffusion(nn.Module):
    """Cosine DDPM schedule, denoising loss (eps, v or x0), DDIM sampling and mask completion.

    Holds only non-persistent buffers (the schedule is rebuilt from the constructor arguments).

    Args:
        noise_steps: T, the number of diffusion steps (1000).
        ddim_steps: default number of DDIM steps for ``ddim_sample`` (100).
        prediction: what the network outputs, ``"eps"``, ``"v"`` or ``"x0"`` (see the module
            docstring).
        grid_frac: share of training timesteps drawn (uniformly) from the ``ddim_steps`` DDIM
            timesteps the sampler queries instead of ``U{1, ..., T-1}`` (0: the anchors'
            uniform draw). With 20 DDIM steps a uniform draw puts only 5 % of the training at
            t > 951, where the sample's overall motion (the learnt mean) is decided.
    """

    def __init__(
        self,
        noise_steps: int = 1000,
        ddim_steps: int = 100,
        prediction: str = "eps",
        grid_frac: float = 0.0,
    ) -> None:
        super().__init__()
        if prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {PREDICTIONS}, got {prediction!r}")
        if not 0.0 <= grid_frac <= 1.0:
            raise ValueError(f"grid_frac must be in [0, 1], got {grid_frac}")
        self.noise_steps = noise_steps
        self.ddim_steps = ddim_steps
        self.prediction = prediction
        self.grid_frac = float(grid_frac)
        ddim_timesteps(noise_steps, ddim_steps)  # validate early
        self.register_buffer("alpha_hat", cosine_alpha_hat(noise_steps).float(), persistent=False)

    def timesteps(self, steps: int | None = None) -> tuple[list[int], list[int]]:
        """DDIM ``(seq, prev)`` sequences for ``steps`` (default ``self.ddim_steps``)."""
        return ddim_timesteps(self.noise_steps, steps or self.ddim_steps)

    def last_timestep(self, steps: int | None = None) -> int:
        """The largest DDIM timestep t* for ``steps`` (991 for 100, 981 for 50, 951 for 20)."""
        return self.timesteps(steps)[0][-1]

    def _ah(self, t: Tensor | int, like: Tensor) -> Tensor:
        """``alpha_hat[t]`` shaped to broadcast against ``like`` (t scalar or (B,))."""
        ah = self.alpha_hat.to(like.dtype)
        if isinstance(t, int):
            return ah[t]
        return ah[t].view(-1, *([1] * (like.dim() - 1)))  # (B, 1, ..., 1)

    def q_sample(self, x0: Tensor, t: Tensor | int, noise: Tensor) -> Tensor:
        """Noise clean data to level ``t``: ``sqrt(ah_t) x0 + sqrt(1 - ah_t) noise``.

        Args:
            x0: (B, ...) clean data.
            t: (B,) long timesteps or one int.
            noise: standard normal noise of ``x0``'s shape.

        Returns:
            ``x_t`` with ``x0``'s shape.
        """
        ah = self._ah(t, x0)
        return ah.sqrt() * x0 + (1 - ah).sqrt() * noise

    def one_step_x0(self, eps: Tensor, x_t: Tensor, t: Tensor | int) -> Tensor:
        """Clean-data estimate from predicted noise: ``(x_t - sqrt(1 - ah_t) eps) / sqrt(ah_t)``.

        This is SwiftDiff's one-step formula at t* (docs/design.md §8); at t* = 981 it amplifies
        the model output by 1 / 0.028 = 35.7.
        """
        ah = self._ah(t, x_t)
        return (x_t - (1 - ah).sqrt() * eps) / ah.sqrt()

    def x0_eps(self, out: Tensor, x_t: Tensor, t: Tensor | int) -> tuple[Tensor, Tensor]:
        """The ``(x_0, eps)`` estimates implied by the network output ``out`` at ``(x_t, t)``.

        Args:
            out: (B, ...) network output (noise for ``"eps"``, velocity for ``"v"``, clean data
                for ``"x0"``).
            x_t: (B, ...) noisy input.
            t: (B,) long timesteps or one int.

        Returns:
            ``(x0, eps)``, each shaped like ``x_t``.
        """
        if self.prediction == "eps":
            return self.one_step_x0(out, x_t, t), out
        ah = self._ah(t, x_t)
        a, b = ah.sqrt(), (1 - ah).sqrt()
        if self.prediction == "x0":
            return out, (x_t - a * out) / b
        return a * x_t - b * out, b * x_t + a * out

    def target(self, x0: Tensor, t: Tensor | int, noise: Tensor) -> Tensor:
        """The network's regression target for ``x_t = q_sample(x0, t, noise)``."""
        if self.prediction == "eps":
            return noise
        if self.prediction == "x0":
            return x0
        ah = self._ah(t, x0)
        return ah.sqrt() * noise - (1 - ah).sqrt() * x0

    def sample_timesteps(
        self, n: int, device: torch.device, generator: torch.Generator | None = None
    ) -> Tensor:
        """Training timesteps: uniform in ``[1, T - 1]`` (the anchor never trains on t = 0), a
        ``grid_frac`` share of them replaced by uniform draws from the DDIM timesteps.

        Returns:
            (n,) long timesteps.
        """
        t = torch.randint(1, self.noise_steps, (n,), device=device, generator=generator)
        if self.grid_frac == 0.0:
            return t
        grid = torch.tensor(self.timesteps()[0], device=device)  # (S,) the sampler's timesteps
        pick = torch.randint(0, len(grid), (n,), device=device, generator=generator)
        on_grid = torch.rand(n, device=device, generator=generator) < self.grid_frac
        return torch.where(on_grid, grid[pick].clamp(min=1), t)

    def denoising_loss(
        self,
        model: Denoiser,
        x0: Tensor,
        cond: Tensor,
        p_uncond: float = 0.2,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """MSE on the network's target (noise, velocity or clean data) with condition dropout.

        The condition is dropped with probability ``p_uncond`` **per sample** (through
        ``cond_mask``); the anchors drop it for the whole batch at once (``mod_train = 0.8``,
        docs/design.md §7). Per-sample dropout has the same expectation with lower variance.

        Args:
            model: the network (see the module docstring).
            x0: (B, L, D) clean DCT coefficients of the full window.
            cond: (B, L, D) DCT of the padded observation.
            p_uncond: probability of dropping the condition of a sample.
            generator: optional RNG for timesteps, noise and dropout.

        Returns:
            Scalar mean squared error on the target (:meth:`target`).
        """
        B = x0.shape[0]
        t = self.sample_timesteps(B, x0.device, generator)  # (B,)
        noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        x_t = self.q_sample(x0, t, noise)
        keep = torch.rand(B, generator=generator, device=x0.device) >= p_uncond  # (B,)
        return F.mse_loss(model(x_t, t, cond, keep), self.target(x0, t, noise))

    @torch.no_grad()
    def x0_error(
        self,
        model: Denoiser,
        x0: Tensor,
        cond: Tensor | None,
        t: int,
        generator: torch.Generator | None = None,
    ) -> float:
        """Mean squared error of the network's clean-data estimate at noise level ``t``.

        A diagnostic of what a trained model has learnt per noise level: the DDIM steps at
        large ``t`` decide a sample's overall motion, and an ε-network learns them last (see
        the module docstring). Compare against ``x0.pow(2).mean()`` (predicting 0).

        Args:
            model: the network.
            x0: (B, L, D) clean coefficients.
            cond: (B, L, D) condition, or None to drop it for every sample.
            t: the timestep, in ``[0, T - 1]``.
            generator: optional RNG for the noise.

        Returns:
            ``mean((x0_hat - x0)^2)`` over all entries.
        """
        noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        x_t = self.q_sample(x0, t, noise)
        t_vec = torch.full((x0.shape[0],), t, device=x0.device, dtype=torch.long)
        x0_hat, _ = self.x0_eps(model(x_t, t_vec, cond, None), x_t, t)
        return F.mse_loss(x0_hat, x0).item()

    def _noise(self, shape: torch.Size, like: Tensor, generator: torch.Generator | None) -> Tensor:
        return torch.randn(shape, generator=generator, device=like.device, dtype=like.dtype)

    def _complete(
        self,
        x: Tensor,
        obs_dct: Tensor,
        prev_t: int,
        proj: Tensor,
        generator: torch.Generator | None,
    ) -> Tensor:
        """Mask completion with the observation noised to ``prev_t`` (fresh noise per sample)."""
        known = self.q_sample(obs_dct, prev_t, self._noise(x.shape, x, generator))  # (B', L, D)
        return x + proj @ (known - x)  # == complete_history(x, known, t_obs, T)

    def ddim_sample(
        self,
        model: Denoiser,
        cond: Tensor,
        n: int,
        t_obs: int,
        n_frames: int,
        steps: int | None = None,
        generator: torch.Generator | None = None,
        x_T: Tensor | None = None,
    ) -> Tensor:
        """DDIM (eta = 0) sampling with mask completion after every step.

        The condition doubles as the known signal of mask completion (``mod_test = 1``).

        Args:
            model: the network (noise, velocity or clean data, as ``prediction`` says).
            cond: (B, L, D) DCT of the padded observation.
            n: N samples per observation.
            t_obs: T_o history frames.
            n_frames: T window frames.
            steps: DDIM steps (default ``self.ddim_steps``).
            generator: optional RNG for the start noise and the completion noise.
            x_T: optional (B, N, L, D) start noise (distillation feeds the same noise to
                teacher and student).

        Returns:
            (B, N, L, D) completed samples. Gradients flow unless the caller disables them.
        """
        B, L, D = cond.shape
        obs = cond[:, None].expand(B, n, L, D).reshape(B * n, L, D)  # (B*N, L, D)
        x = self._noise(obs.shape, obs, generator) if x_T is None else x_T.reshape(B * n, L, D)
        proj = history_projector(L, t_obs, n_frames, dtype=obs.dtype, device=obs.device)
        ah = self.alpha_hat.to(obs.dtype)
        seq, prev = self.timesteps(steps)
        for t, t_prev in zip(reversed(seq), reversed(prev), strict=True):
            t_vec = torch.full((B * n,), t, device=obs.device, dtype=torch.long)
            x0, eps = self.x0_eps(model(x, t_vec, obs, None), x, t)
            x = ah[t_prev].sqrt() * x0 + (1 - ah[t_prev]).sqrt() * eps  # Song et al. Eq. 12
            x = self._complete(x, obs, t_prev, proj, generator)
        return x.view(B, n, L, D)

    def one_step_sample(
        self,
        model: Denoiser,
        cond: Tensor,
        n: int,
        t_obs: int,
        n_frames: int,
        t_star: int,
        generator: torch.Generator | None = None,
        x_T: Tensor | None = None,
        complete: bool = True,
    ) -> Tensor:
        """One-step sampling (SwiftDiff): the ``x0`` implied by ``model(x_T, t*)`` at t*.

        With ``prediction="eps"`` this is ``one_step_x0(model(x_T, t*), x_T, t*)``.

        Args:
            model: the network (SwiftDiff's MLP ignores ``t``).
            cond: (B, L, D) DCT of the padded observation.
            n: N samples per observation.
            t_obs: T_o history frames.
            n_frames: T window frames.
            t_star: the timestep fed to the model and used in the formula (981 for DDIM 50).
            generator: optional RNG.
            x_T: optional (B, N, L, D) start noise.
            complete: mask-complete with ``prev_t = 0`` as the anchor does (False gives the raw
                one-step estimate, used as the distillation target/prediction).

        Returns:
            (B, N, L, D) samples.
        """
        B, L, D = cond.shape
        obs = cond[:, None].expand(B, n, L, D).reshape(B * n, L, D)  # (B*N, L, D)
        x = self._noise(obs.shape, obs, generator) if x_T is None else x_T.reshape(B * n, L, D)
        t_vec = torch.full((B * n,), t_star, device=obs.device, dtype=torch.long)
        x0, _ = self.x0_eps(model(x, t_vec, obs, None), x, t_star)
        if complete:
            proj = history_projector(L, t_obs, n_frames, dtype=obs.dtype, device=obs.device)
            x0 = self._complete(x0, obs, 0, proj, generator)
        return x0.view(B, n, L, D)
