"""LastFrame padding of an observation to the full window (the TransFusion/LTD convention)."""

from __future__ import annotations

import torch
from torch import Tensor


def pad_last_frame(obs: Tensor, n_total: int) -> Tensor:
    """Repeat the last observed frame until the sequence has ``n_total`` frames.

    Args:
        obs: (..., T_o, D) observation (any trailing feature shape after the time axis is fine
            as long as time is dim -2).
        n_total: T, the length of the padded sequence (``T >= T_o``).

    Returns:
        (..., T, D) new tensor; ``obs`` is not modified.
    """
    if obs.dim() < 2:
        raise ValueError(f"pad_last_frame expects (..., T_o, D), got shape {tuple(obs.shape)}")
    t_obs = obs.shape[-2]
    if t_obs < 1 or n_total < t_obs:
        raise ValueError(f"need 1 <= T_o ({t_obs}) <= n_total ({n_total})")
    last = obs[..., -1:, :].expand(*obs.shape[:-2], n_total - t_obs, obs.shape[-1])
    return torch.cat([obs, last], dim=-2)  # (..., T, D)
