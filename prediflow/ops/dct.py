"""Orthonormal DCT-II over the time axis.

Row k, column i of the (T, T) matrix is ``w_k cos(pi (i + 1/2) k / T)`` with ``w_0 = sqrt(1/T)``
and ``w_k = sqrt(2/T)`` for ``k > 0`` (identical to ``scipy.fft.dct(type=2, norm="ortho")``).
Keeping the first L rows gives ``Y = D_L @ X`` with ``X`` of shape (T, D); the inverse of the
truncated transform is ``X = D_L^T @ Y`` (the matrix is orthonormal, so its inverse is its
transpose). This is the frequency representation used by TransFusion, SwiftDiff and PrediFlow.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from prediflow.ops.padding import pad_last_frame


def dct_matrix(
    n_frames: int,
    n_dct: int | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """Build the orthonormal DCT-II matrix (rows = coefficients).

    Args:
        n_frames: T, the number of frames transformed.
        n_dct: L, the number of low-frequency rows kept (default: all T).
        dtype: dtype of the result (built in float64, then cast).
        device: device of the result.

    Returns:
        (L, T) matrix ``D_L``.

    Raises:
        ValueError: if ``n_frames < 1`` or ``n_dct`` is outside ``[1, n_frames]``.
    """
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    n_dct = n_frames if n_dct is None else n_dct
    if not 1 <= n_dct <= n_frames:
        raise ValueError(f"n_dct must be in [1, {n_frames}], got {n_dct}")
    k = torch.arange(n_dct, dtype=torch.float64, device=device)[:, None]
    i = torch.arange(n_frames, dtype=torch.float64, device=device)[None, :]
    mat = torch.cos(math.pi * (i + 0.5) * k / n_frames) * math.sqrt(2.0 / n_frames)
    mat[0] = mat[0] / math.sqrt(2.0)
    return mat.to(dtype)


def to_dct(x: Tensor, n_dct: int | None = None) -> Tensor:
    """Transform the time axis of ``x`` to its first ``n_dct`` DCT coefficients.

    Args:
        x: (..., T, D) signal.
        n_dct: L coefficients kept (default: all T).

    Returns:
        (..., L, D) coefficients, same dtype and device as ``x``.
    """
    if x.dim() < 2:
        raise ValueError(f"to_dct expects (..., T, D), got shape {tuple(x.shape)}")
    mat = dct_matrix(x.shape[-2], n_dct, dtype=x.dtype, device=x.device)  # (L, T)
    return torch.matmul(mat, x)  # (..., L, D)


def from_dct(y: Tensor, n_frames: int) -> Tensor:
    """Inverse of :func:`to_dct`: reconstruct ``n_frames`` frames from L coefficients.

    Args:
        y: (..., L, D) coefficients.
        n_frames: T frames of the reconstructed signal (``T >= L``).

    Returns:
        (..., T, D) low-pass reconstruction.
    """
    if y.dim() < 2:
        raise ValueError(f"from_dct expects (..., L, D), got shape {tuple(y.shape)}")
    mat = dct_matrix(n_frames, y.shape[-2], dtype=y.dtype, device=y.device)  # (L, T)
    return torch.matmul(mat.transpose(0, 1), y)  # (..., T, D)


def observation_dct(obs: Tensor, dct: Tensor) -> Tensor:
    """DCT of the LastFrame-padded observation: the condition every network is given.

    The T_o observed frames are padded to the window's T frames by repeating the last one
    (:func:`~prediflow.ops.padding.pad_last_frame`), then the first L coefficients are kept:
    ``C = D_L @ pad(obs)`` (docs/design.md §4).

    Args:
        obs: (..., T_o, D) observed frames, T_o <= T.
        dct: (L, T) matrix ``D_L`` of :func:`dct_matrix`; cast to ``obs``'s dtype.

    Returns:
        (..., L, D) condition, in ``obs``'s dtype.
    """
    padded = pad_last_frame(obs, dct.shape[-1])  # (..., T, D)
    return torch.matmul(dct.to(obs.dtype), padded)  # (..., L, D)
