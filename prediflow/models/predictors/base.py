"""The coarse-predictor interface, its frozen wrapper and the shared diffusion predictor.

Every predictor works on the DCT of the full window of ``T = T_o + T_p`` frames
(docs/design.md §4):
``cond = observation_dct(obs_flat, D_L)`` (B, L, D) and
``sample(cond, n) -> (B, N, L, D)``, the first L coefficients of N full-window predictions whose
history is completed from the observation. ``predict`` is the convenience path from raw
observations (B, T_o, J, 3) to future frames (B, N, T_p, J, 3).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from prediflow.models.predictors.diffusion import GaussianDiffusion
from prediflow.ops.dct import dct_matrix, observation_dct


def n_params(module: nn.Module, trainable_only: bool = False) -> int:
    """Count the parameters of ``module`` (only those with ``requires_grad`` if asked)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)


class Predictor(nn.Module):
    """Base class of coarse predictors: window sizes, DCT buffers and the common interface.

    Args:
        t_obs: T_o, observed frames.
        t_pred: T_p, predicted frames.
        n_joints: J, human joints (D = 3J features per frame, joint-major).
        n_dct: L, DCT coefficients kept over the T-frame window.
        data_scale: the model works on ``(x - last observed pose) / data_scale``; 0.1 m puts
            the motion of hrc_sim at about unit scale (see :meth:`offset`).
    """

    def __init__(
        self, t_obs: int, t_pred: int, n_joints: int, n_dct: int = 20, data_scale: float = 1.0
    ) -> None:
        super().__init__()
        if not data_scale > 0:
            raise ValueError(f"data_scale must be > 0, got {data_scale}")
        # Centred coefficients are divided by this before the network sees them (and samples
        # multiplied back), so the diffusion works at roughly unit scale.
        self.data_scale = float(data_scale)
        if t_obs < 1 or t_pred < 1:
            raise ValueError(f"t_obs ({t_obs}) and t_pred ({t_pred}) must be >= 1")
        self.t_obs = t_obs
        self.t_pred = t_pred
        self.n_joints = n_joints
        self.n_frames = t_obs + t_pred
        self.n_dct = n_dct
        self.dim = 3 * n_joints
        # Constants, rebuilt from the constructor arguments: kept out of the state dict.
        self.register_buffer("dct", dct_matrix(self.n_frames, n_dct), persistent=False)

    def condition(self, human_obs: Tensor) -> Tensor:
        """DCT of the LastFrame-padded observation.

        Args:
            human_obs: (B, T_o, J, 3) observation (or already flat, (B, T_o, D)).

        Returns:
            (B, L, D) condition.
        """
        obs = human_obs.flatten(-2) if human_obs.dim() == 4 else human_obs  # (B, T_o, D)
        if obs.shape[-2:] != (self.t_obs, self.dim):
            raise ValueError(
                f"expected (B, {self.t_obs}, {self.n_joints}, 3), got {tuple(human_obs.shape)}"
            )
        return observation_dct(obs, self.dct)  # (B, L, D)

    def to_dct(self, x: Tensor) -> Tensor:
        """(..., T, D) frames -> (..., L, D) coefficients with the stored matrix."""
        return self.dct.to(x.dtype) @ x

    def to_time(self, y: Tensor) -> Tensor:
        """(..., L, D) coefficients -> (..., T, D) low-pass frames with the stored matrix."""
        return self.dct.to(y.dtype).T @ y

    def offset(self, cond: Tensor) -> Tensor:
        """The pose the model works relative to: (B, L, D) condition -> (B, D).

        The last frame of the low-passed padded observation (the held last observed pose, up to
        the DCT's ringing). It is a function of the condition alone, so training and sampling
        centre identically. Positions are absolute in the robot-base frame, so without centring
        the first DCT coefficient is ~sqrt(T)·1 m ≈ 12: far off the unit scale diffusion
        schedules assume (the anchors avoid it with root-relative poses).
        """
        return self.to_time(cond)[..., -1, :]

    def shift(self, offset: Tensor) -> Tensor:
        """DCT coefficients of a constant pose over the window: (B, D) -> (B, L, D)."""
        ones = self.dct.to(offset.dtype).sum(dim=-1)  # (L,) = D_L @ 1
        return ones[:, None] * offset[..., None, :]

    def center_window(self, x_full: Tensor) -> tuple[Tensor, Tensor]:
        """(B, T, D) window -> centred, scaled ``(window (B, T, D), condition (B, L, D))``.

        Both are ``(x - offset) / data_scale``: the model's working coordinates.
        """
        if x_full.shape[-2:] != (self.n_frames, self.dim):
            raise ValueError(
                f"expected (B, {self.n_frames}, {self.dim}) windows, got {tuple(x_full.shape)}"
            )
        cond = self.condition(x_full[:, : self.t_obs])  # (B, L, D)
        off = self.offset(cond)  # (B, D)
        s = self.data_scale
        return (x_full - off[:, None]) / s, (cond - self.shift(off)) / s

    @torch.no_grad()
    def sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """Draw N completed full-window predictions.

        Args:
            cond: (B, L, D) DCT of the padded observation.
            n: N samples per observation.
            generator: optional RNG (on ``cond``'s device).

        Returns:
            (B, N, L, D) DCT coefficients of the full window.
        """
        if cond.dim() != 3 or cond.shape[-2:] != (self.n_dct, self.dim):
            raise ValueError(
                f"cond must be (B, {self.n_dct}, {self.dim}), got {tuple(cond.shape)}"
            )
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        shift = self.shift(self.offset(cond))  # (B, L, D)
        s = self.data_scale
        return self._sample((cond - shift) / s, n, generator) * s + shift[:, None]

    def _sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """Sample in centred coordinates: (B, L, D) centred condition -> (B, N, L, D)."""
        raise NotImplementedError

    def loss(self, x_full: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Training loss on ground-truth windows.

        Args:
            x_full: (B, T, D) flat full windows (history + future).
            generator: optional RNG for the loss's noise.

        Returns:
            Scalar loss.
        """
        raise NotImplementedError

    def split_window(self, x_full: Tensor) -> tuple[Tensor, Tensor]:
        """(B, T, D) window -> centred ``(x0 (B, L, D), cond (B, L, D))`` for DCT training."""
        x_c, cond_c = self.center_window(x_full)
        return self.to_dct(x_c), cond_c

    @torch.no_grad()
    def predict(
        self, human_obs: Tensor, n: int, generator: torch.Generator | None = None
    ) -> Tensor:
        """Predict future frames from raw observations.

        Args:
            human_obs: (B, T_o, J, 3) observation.
            n: N samples.
            generator: optional RNG.

        Returns:
            (B, N, T_p, J, 3) future frames (low-pass reconstruction of the sampled DCT).
        """
        y = self.sample(self.condition(human_obs), n, generator)  # (B, N, L, D)
        future = self.to_time(y)[..., self.t_obs :, :]  # (B, N, T_p, D)
        return future.unflatten(-1, (self.n_joints, 3))  # (B, N, T_p, J, 3)


class DiffusionPredictor(Predictor):
    """A denoising network with :class:`GaussianDiffusion` (TransFusion, HumanMAC).

    ``sample`` is DDIM with mask completion (``ddim_steps`` steps, no gradients); ``loss`` is the
    denoising loss (on the noise, the velocity or the clean data, as ``prediction`` says) on
    ``x0 = to_dct(x_full)`` with per-sample condition dropout ``p_uncond``.

    Args:
        net: ``net(x_t, t, cond, cond_mask) -> eps, v or x0`` (B, L, D).
        t_obs, t_pred, n_joints, n_dct: see :class:`Predictor`.
        noise_steps: diffusion steps of the schedule.
        ddim_steps: DDIM steps used by ``sample``.
        p_uncond: condition-dropout probability during training.
        prediction: ``"eps"`` (the anchors), ``"v"`` or ``"x0"``; see the ``diffusion`` docstring.
        grid_frac: share of training timesteps on the DDIM grid (``GaussianDiffusion``).
    """

    def __init__(
        self,
        net: nn.Module,
        t_obs: int,
        t_pred: int,
        n_joints: int,
        n_dct: int = 20,
        noise_steps: int = 1000,
        ddim_steps: int = 100,
        p_uncond: float = 0.2,
        data_scale: float = 1.0,
        prediction: str = "eps",
        grid_frac: float = 0.0,
    ) -> None:
        super().__init__(t_obs, t_pred, n_joints, n_dct, data_scale)
        self.net = net
        self.diffusion = GaussianDiffusion(noise_steps, ddim_steps, prediction, grid_frac)
        self.ddim_steps = ddim_steps
        self.p_uncond = p_uncond

    @torch.no_grad()
    def _sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """DDIM + mask completion in centred coordinates; see :meth:`Predictor.sample`."""
        return self.diffusion.ddim_sample(
            self.net, cond, n, self.t_obs, self.n_frames, self.ddim_steps, generator
        )

    def loss(self, x_full: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Denoising loss on the full-window DCT; see :meth:`Predictor.loss`."""
        x0, cond = self.split_window(x_full)
        return self.diffusion.denoising_loss(self.net, x0, cond, self.p_uncond, generator)


def unwrap(predictor: nn.Module) -> nn.Module:
    """The predictor itself: a :class:`FrozenPredictor`'s wrapped one, anything else unchanged."""
    return getattr(predictor, "predictor", predictor)


class FrozenPredictor(nn.Module):
    """Wrap a trained predictor so that it always runs in eval mode without gradients.

    ``train()`` on any outer module keeps the wrapped predictor in eval mode: SwiftDiff's MLP and
    the transformers have dropout, and sampling a frozen predictor in train mode would change its
    outputs (docs/design.md §11). Sampling runs under ``torch.no_grad`` rather than
    ``inference_mode`` so that the drafts can be fed to a refiner that is being trained
    (inference tensors cannot be saved for backward).

    Args:
        predictor: the trained predictor; its parameters get ``requires_grad=False``.
    """

    def __init__(self, predictor: Predictor) -> None:
        super().__init__()
        self.predictor = predictor
        self.predictor.requires_grad_(False)
        self.predictor.eval()

    def train(self, mode: bool = True) -> FrozenPredictor:
        """Set the wrapper's mode but keep the wrapped predictor in eval mode."""
        super().train(mode)
        self.predictor.eval()
        return self

    @property
    def t_obs(self) -> int:
        """T_o of the wrapped predictor."""
        return self.predictor.t_obs

    @property
    def t_pred(self) -> int:
        """T_p of the wrapped predictor."""
        return self.predictor.t_pred

    @property
    def n_dct(self) -> int:
        """L of the wrapped predictor."""
        return self.predictor.n_dct

    @property
    def dim(self) -> int:
        """D of the wrapped predictor."""
        return self.predictor.dim

    def condition(self, human_obs: Tensor) -> Tensor:
        """See :meth:`Predictor.condition`."""
        return self.predictor.condition(human_obs)

    @torch.no_grad()
    def sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """See :meth:`Predictor.sample`; always eval mode, never tracked by autograd."""
        self.predictor.eval()
        return self.predictor.sample(cond, n, generator)

    @torch.no_grad()
    def predict(
        self, human_obs: Tensor, n: int, generator: torch.Generator | None = None
    ) -> Tensor:
        """See :meth:`Predictor.predict`."""
        self.predictor.eval()
        return self.predictor.predict(human_obs, n, generator)
