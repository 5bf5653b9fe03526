"""Multimodal ground truth: windows whose last observed poses are close share their futures.

Protocol (docs/design.md §6, DLow [Yuan & Kitani, ECCV 2020] / TransFusion): over the whole
evaluation split take the last observed pose of every window, flattened to a 3J vector; the
multimodal set of window i is every window j with ``||x_i - x_j||_2 < threshold`` (Euclidean
over all 3J coordinates, **strict** ``<``), so it always contains i itself (distance 0). No window
is dropped for having a set of one. Thresholds in the literature: 0.5 (H36M, HumanEva), 0.4
(AMASS).

The reference code builds the full W x W float64 distance matrix (1.3 GB for 12.7k windows).
Here rows are processed ``chunk_size`` at a time, so the largest intermediate is a
(chunk_size, W) float64 block. Each block uses the fast expansion
``||a||^2 + ||b||^2 - 2 <a, b>``; pairs whose value lies within a rounding margin of the
threshold are re-checked with the direct ``sqrt(sum((a - b)^2))``, so the result matches
``scipy.spatial.distance.pdist`` even for pairs at the threshold.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

# Relative rounding margin of the expansion (generous: float64 eps is 2.2e-16).
_REL_MARGIN = 1e-10
# Pairs re-checked exactly per vectorised step.
_EXACT_BLOCK = 1 << 16


def _as_float64(x: np.ndarray | Tensor) -> np.ndarray:
    if isinstance(x, Tensor):
        x = x.detach().cpu().to(torch.float64).numpy()
    return np.ascontiguousarray(x, dtype=np.float64)


def row_chunks(n_rows: int, chunk_size: int) -> list[tuple[int, int]]:
    """Split ``range(n_rows)`` into consecutive ``[start, stop)`` blocks of ``chunk_size`` rows.

    Args:
        n_rows: W, number of rows.
        chunk_size: maximal rows per block (>= 1).

    Returns:
        List of ``(start, stop)`` pairs covering ``[0, n_rows)``.
    """
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    return [(s, min(s + chunk_size, n_rows)) for s in range(0, n_rows, chunk_size)]


def multimodal_index(
    last_obs_poses: np.ndarray | Tensor, threshold: float, chunk_size: int = 1024
) -> list[np.ndarray]:
    """Find, for every window, the windows whose last observed pose is within ``threshold``.

    Args:
        last_obs_poses: (W, 3J) last observed pose of each window, flattened joint-major.
        threshold: distance threshold in metres (> 0); a pair at exactly ``threshold`` is
            **not** included (strict ``<``).
        chunk_size: rows of the distance matrix computed at once; peak memory is about
            ``chunk_size * W * 10`` bytes instead of ``W * W * 8``.

    Returns:
        W sorted int64 arrays; entry i holds the indices j with ``||x_i - x_j|| < threshold``,
        including i itself.

    Raises:
        ValueError: if the input is not (W, 3J), holds NaN/inf, or ``threshold <= 0``.
    """
    x = _as_float64(last_obs_poses)
    if x.ndim != 2:
        raise ValueError(f"last_obs_poses must have shape (W, 3J), got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("last_obs_poses contains NaN or inf values")
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be finite and > 0, got {threshold}")
    W = x.shape[0]
    sq = np.einsum("ij,ij->i", x, x)  # (W,)
    thr2 = float(threshold) ** 2
    sq_max = float(sq.max()) if W else 0.0
    out: list[np.ndarray] = []
    for start, stop in row_chunks(W, chunk_size):
        d2 = x[start:stop] @ x.T  # (c, W), then turned into squared distances in place
        d2 *= -2.0
        d2 += sq[None, :]
        d2 += sq[start:stop, None]
        margin = _REL_MARGIN * (sq[start:stop, None] + sq_max) + 1e-300  # (c, 1)
        inside = d2 < thr2 - margin  # (c, W) certainly inside
        # Only pairs in the rounding band around the threshold need the exact distance
        # (boolean temporaries only: no second float64 block).
        rows, cols = np.nonzero(~inside & (d2 <= thr2 + margin))
        del d2
        for k in range(0, rows.size, _EXACT_BLOCK):
            r, c = rows[k : k + _EXACT_BLOCK], cols[k : k + _EXACT_BLOCK]
            diff = x[start + r] - x[c]  # (n, 3J)
            ok = np.sqrt((diff * diff).sum(axis=1)) < threshold
            inside[r[ok], c[ok]] = True
        hit_rows, hit_cols = np.nonzero(inside)  # row-major, so columns sorted per row
        bounds = np.searchsorted(hit_rows, np.arange(stop - start + 1))
        out.extend(
            hit_cols[bounds[i] : bounds[i + 1]].astype(np.int64) for i in range(stop - start)
        )
    return out


def multimodal_stats(index: Sequence[np.ndarray], min_similar: int = 10) -> dict[str, float]:
    """Summarise a multimodal index (how multimodal the evaluation split is).

    "Similar samples" count the *other* windows in a set, excluding the window itself, as in
    the paper's "fewer than 10 similar samples".

    Args:
        index: output of :func:`multimodal_index`, W arrays.
        min_similar: threshold for ``share_few_similar``.

    Returns:
        Dict with ``n_windows``; ``share_unique_future`` (share of windows whose set is only
        themselves); ``share_few_similar`` (share with fewer than ``min_similar`` other windows,
        i.e. ``len(set) - 1 < min_similar``); ``min_similar``; ``mean_similar`` and
        ``median_similar`` (other windows per set).

    Raises:
        ValueError: if ``index`` is empty.
    """
    if len(index) == 0:
        raise ValueError("index must hold at least one window")
    similar = np.array([len(i) - 1 for i in index], dtype=np.int64)  # excluding self
    return {
        "n_windows": float(len(index)),
        "share_unique_future": float(np.mean(similar == 0)),
        "share_few_similar": float(np.mean(similar < min_similar)),
        "min_similar": float(min_similar),
        "mean_similar": float(similar.mean()),
        "median_similar": float(np.median(similar)),
    }


def gather_multimodal_gt(
    index: Sequence[np.ndarray],
    futures: np.ndarray | Tensor,
    window_ids: Sequence[int] | np.ndarray | Tensor | None = None,
) -> list[Tensor]:
    """Collect the multimodal ground-truth futures of some windows.

    Args:
        index: output of :func:`multimodal_index` over the same W windows as ``futures``.
        futures: (W, T_p, J, 3) true future of every window.
        window_ids: which windows to gather (e.g. a batch's dataset indices); default all.

    Returns:
        One (G_b, T_p, J, 3) tensor per requested window, on ``futures``' device and dtype,
        ready for ``MotionMetrics.update(..., mm_gt=...)`` (prediflow.evaluation uses it).

    Raises:
        ValueError: if ``futures`` is not (W, T_p, J, 3) with W = ``len(index)``.
    """
    fut = torch.as_tensor(futures)
    if fut.dim() != 4 or fut.shape[-1] != 3 or fut.shape[0] != len(index):
        raise ValueError(
            f"futures must have shape (W, T_p, J, 3) with W = {len(index)}, got {tuple(fut.shape)}"
        )
    ids = range(len(index)) if window_ids is None else [int(i) for i in window_ids]
    return [
        fut.index_select(0, torch.as_tensor(index[i], dtype=torch.long, device=fut.device))
        for i in ids
    ]
