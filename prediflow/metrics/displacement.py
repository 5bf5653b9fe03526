"""Displacement metrics of stochastic motion prediction: ADE/FDE, MPJPE, MMADE/MMFDE, horizons.

This module is the one definition of the evaluation protocol (docs/design.md §6, the DLow /
HumanMAC / TransFusion convention [Yuan & Kitani, DLow, ECCV 2020]). Every number is per window
first, then the plain mean over windows.

Distance. For a sample ``x`` and a ground truth ``y`` of shape (T_p, J, 3) the per-frame
distance is the L2 norm of the **whole flattened 3J pose vector**,
``d_t = || x_t - y_t ||_2`` over all ``3J`` coordinates (metres). This is *not* MPJPE (which
averages per-joint norms); the two differ by a factor of roughly ``sqrt(J)``.

* ``ADE(x, y) = mean_t d_t`` and ``FDE(x, y) = d_{T_p}`` (the last predicted frame).
* ``ade_best / ade_median / ade_worst`` = min / median / max of ``ADE(x_s, gt)`` over the S
  samples of one window (likewise ``fde_*``). The median is ``torch.median``'s **lower
  median**: for an even S it is the lower of the two middle values (the S//2-th smallest,
  1-based: the 25th of 50), never their mean.
* Per-joint error, reported next to the whole-pose norm: ``e_tj = || x_tj - y_tj ||_2`` (the
  3-D Euclidean error of joint j, metres) and ``MPJPE(x, y) = mean_t mean_j e_tj``.
  ``mpjpe_best / mpjpe_median / mpjpe_worst`` follow the same sample rule as ADE and FDE: min /
  lower median / max of ``MPJPE(x_s, gt)`` over the S samples, each metric choosing its own
  sample. The sample with the best MPJPE need not be the one with the best ADE:
  ``mpjpe_best`` is at most (not equal to) the MPJPE of the ADE-best sample. Per frame,
  ``d_t / J <= mean_j e_tj <= d_t / sqrt(J)`` (Cauchy-Schwarz; equality on the right when every
  joint has the same error), so ``MPJPE <= ADE / sqrt(J)``: 34 joints put the whole-pose
  norm at least 5.8 times the MPJPE.
* Multimodal ground truth: ``mm_gt[b]`` holds the futures of the G_b windows whose last
  observed pose is strictly closer than a threshold (``<``, not ``<=``) to window b's; the set
  contains window b's own future (see :mod:`prediflow.data.multimodal`). For each g in the set
  take the min / median / max over samples of ``ADE(x_s, y_g)`` (or FDE), then the mean over
  the G_b ground truths: ``mmade_best = mean_g min_s ADE(x_s, y_g)`` and so on. No window is
  skipped, including windows whose set holds only their own future.
* Horizon errors: for a horizon ``h`` seconds at ``fps`` frames per second the frame index is
  ``round(h * fps) - 1`` (0-based; 1.0 s at 60 Hz is frame 59, the 60th predicted frame), so
  the horizon equal to the prediction length equals FDE. Keys are ``fde_<h>s_<stat>`` with h
  formatted by ``f"{h:g}"``: ``fde_0.5s_best``, ``fde_1s_median``, ``fde_1.5s_worst``,
  ``fde_2s_best``.
* Every window has equal weight in a mean over windows, whatever its multimodal set size.

Outputs follow ``pred``'s device and dtype; ground truths are moved and cast to match it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

STATS = ("best", "median", "worst")
ADE_FDE_KEYS = tuple(f"{m}_{s}" for m in ("ade", "fde") for s in STATS)
MPJPE_KEYS = tuple(f"mpjpe_{s}" for s in STATS)
# The keys per_window_metrics always returns (the accumulator's base rows).
BASE_KEYS = (*ADE_FDE_KEYS, *MPJPE_KEYS)
MM_KEYS = tuple(f"mm{k}" for k in ADE_FDE_KEYS)

# Bound on the number of elements of one (chunk, S, T_p, J, 3) difference tensor for MM metrics.
_MAX_CHUNK_ELEMENTS = 1 << 25


def all_finite(x: Tensor) -> bool:
    """Whether a floating-point tensor holds no NaN and no ±inf (True when empty).

    One reduction pass instead of ``isfinite(x).all()``'s boolean temporary (17x faster on a
    (8, 50, 120, 24, 3) float32 tensor on one core): ``aminmax`` propagates NaN, and an inf
    is the minimum or the maximum, so both extremes are finite iff every element is.
    """
    if x.numel() == 0:
        return True
    lo, hi = torch.aminmax(x)
    return bool(torch.isfinite(lo) & torch.isfinite(hi))


def _check_finite(name: str, x: Tensor) -> None:
    if not all_finite(x):
        raise ValueError(f"{name} contains NaN or inf values")


def _check_pred_gt(pred: Tensor, gt: Tensor) -> Tensor:
    """Validate shapes and values; return ``gt`` on ``pred``'s device and dtype."""
    if pred.dim() != 5 or pred.shape[-1] != 3:
        raise ValueError(f"pred must have shape (B, S, T_p, J, 3), got {tuple(pred.shape)}")
    B, S, Tp, J, _ = pred.shape
    if S < 1 or Tp < 1:
        raise ValueError(f"pred needs S >= 1 and T_p >= 1, got shape {tuple(pred.shape)}")
    if tuple(gt.shape) != (B, Tp, J, 3):
        raise ValueError(
            f"gt must have shape (B, T_p, J, 3) = {(B, Tp, J, 3)}, got {tuple(gt.shape)}"
        )
    if not pred.is_floating_point():
        raise ValueError(f"pred must be a floating-point tensor, got {pred.dtype}")
    _check_finite("pred", pred)
    gt = gt.to(device=pred.device, dtype=pred.dtype)
    _check_finite("gt", gt)
    return gt


def _reduce_samples(x: Tensor, prefix: str) -> dict[str, Tensor]:
    """Min / lower median / max over the last (sample) axis of ``x``."""
    return {
        f"{prefix}_best": x.min(dim=-1).values,
        f"{prefix}_median": x.median(dim=-1).values,  # lower median for even S
        f"{prefix}_worst": x.max(dim=-1).values,
    }


def frame_distances(pred: Tensor, gt: Tensor) -> Tensor:
    """Compute the flattened-pose L2 distance of every frame.

    Args:
        pred: (..., T_p, J, 3) predicted poses.
        gt: ground-truth poses broadcastable to ``pred`` (e.g. (B, 1, T_p, J, 3) against
            (B, S, T_p, J, 3)).

    Returns:
        (..., T_p) distances ``|| pred_t - gt_t ||_2`` over the 3J coordinates of each frame.
    """
    return torch.linalg.vector_norm(pred - gt, dim=(-2, -1))  # (..., T_p)


def joint_distances(pred: Tensor, gt: Tensor) -> Tensor:
    """Compute the 3-D Euclidean error of every joint in every frame.

    Args:
        pred: (..., T_p, J, 3) predicted poses.
        gt: ground-truth poses broadcastable to ``pred``.

    Returns:
        (..., T_p, J) errors ``|| pred_tj - gt_tj ||_2`` in the units of the inputs (metres);
        their mean over joints and frames is MPJPE.
    """
    return _joint_norms(pred - gt)


def _joint_norms(diff: Tensor) -> Tensor:
    """(..., J, 3) -> (..., J) Euclidean norms of the last axis.

    Three strided multiply-adds instead of ``vector_norm(dim=-1)``: a reduction over an axis of
    3 is about 5x slower on a CPU than the elementwise form, and this runs on every sample.
    """
    x, y, z = diff.unbind(dim=-1)
    sq = x * x
    sq.addcmul_(y, y).addcmul_(z, z)
    return sq.sqrt_()


def _multimodal_window(pred_b: Tensor, mm_b: Tensor) -> dict[str, Tensor]:
    """MM metrics of one window: pred_b (S, T_p, J, 3), mm_b (G, T_p, J, 3) -> 0-dim each."""
    S, Tp, J, _ = pred_b.shape
    G = mm_b.shape[0]
    chunk = max(1, _MAX_CHUNK_ELEMENTS // (S * Tp * J * 3))
    parts: dict[str, list[Tensor]] = {k: [] for k in MM_KEYS}
    for g0 in range(0, G, chunk):
        d = frame_distances(pred_b[None], mm_b[g0 : g0 + chunk, None])  # (g, S, T_p)
        stats = _reduce_samples(d.mean(dim=-1), "mmade") | _reduce_samples(d[..., -1], "mmfde")
        for k, v in stats.items():  # each (g,)
            parts[k].append(v)
    return {k: torch.cat(v).mean() for k, v in parts.items()}


def per_window_metrics(
    pred: Tensor, gt: Tensor, mm_gt: Sequence[Tensor] | None = None
) -> dict[str, Tensor]:
    """Compute ADE/FDE (and MMADE/MMFDE) best/median/worst for every window.

    Args:
        pred: (B, S, T_p, J, 3) S predicted futures per window.
        gt: (B, T_p, J, 3) the true future of each window.
        mm_gt: optional list of B tensors, entry b of shape (G_b, T_p, J, 3) with G_b >= 1: the
            multimodal ground truths of window b (including its own future). ``None`` skips the
            ``mm*`` keys.

    Returns:
        Dict of (B,) tensors with keys ``ade_best, ade_median, ade_worst, fde_best,
        fde_median, fde_worst``, ``mpjpe_best, mpjpe_median, mpjpe_worst`` and, with
        ``mm_gt``, ``mmade_best, mmade_median, mmade_worst, mmfde_best, mmfde_median,
        mmfde_worst``.

    Raises:
        ValueError: on a wrong shape, a non-finite value or an empty multimodal set.
    """
    gt = _check_pred_gt(pred, gt)
    B, S, Tp, J, _ = pred.shape
    diff = pred - gt[:, None]  # (B, S, T_p, J, 3), shared by both conventions
    d = torch.linalg.vector_norm(diff, dim=(-2, -1))  # (B, S, T_p), as frame_distances
    out = _reduce_samples(d.mean(dim=-1), "ade") | _reduce_samples(d[..., -1], "fde")
    e = _joint_norms(diff)  # (B, S, T_p, J)
    out |= _reduce_samples(e.mean(dim=(-2, -1)), "mpjpe")
    if mm_gt is None:
        return out
    if len(mm_gt) != B:
        raise ValueError(f"mm_gt must be a list of B = {B} tensors, got {len(mm_gt)}")
    rows: list[dict[str, Tensor]] = []
    for b, mm_b in enumerate(mm_gt):
        if mm_b.dim() != 4 or tuple(mm_b.shape[1:]) != (Tp, J, 3) or mm_b.shape[0] < 1:
            raise ValueError(
                f"mm_gt[{b}] must have shape (G_b, T_p, J, 3) = (G_b >= 1, {Tp}, {J}, 3), "
                f"got {tuple(mm_b.shape)}"
            )
        mm_b = mm_b.to(device=pred.device, dtype=pred.dtype)
        _check_finite(f"mm_gt[{b}]", mm_b)
        rows.append(_multimodal_window(pred[b], mm_b))
    for k in MM_KEYS:
        out[k] = torch.stack([r[k] for r in rows])  # (B,)
    return out


def evaluate_samples(
    pred: Tensor, gt: Tensor, mm_gt: Sequence[Tensor] | None = None
) -> dict[str, Tensor]:
    """Compute the protocol's displacement metrics, averaged with equal weight per window.

    Args:
        pred: (B, S, T_p, J, 3) S predicted futures per window.
        gt: (B, T_p, J, 3) the true future of each window.
        mm_gt: optional list of B tensors (G_b, T_p, J, 3), see :func:`per_window_metrics`.

    Returns:
        Dict of 0-dim tensors: the mean over the B windows of each key of
        :func:`per_window_metrics`.

    Raises:
        ValueError: on a wrong shape, a non-finite value or an empty multimodal set.
    """
    return {k: v.mean() for k, v in per_window_metrics(pred, gt, mm_gt).items()}


def horizon_key(horizon_s: float, stat: str) -> str:
    """Name the metric key of one horizon, e.g. ``horizon_key(0.5, "best") == "fde_0.5s_best"``.

    Args:
        horizon_s: horizon in seconds.
        stat: one of ``"best"``, ``"median"``, ``"worst"``.

    Returns:
        ``f"fde_{horizon_s:g}s_{stat}"``.
    """
    return f"fde_{horizon_s:g}s_{stat}"


def horizon_frame(horizon_s: float, fps: float) -> int:
    """Return the 0-based predicted-frame index of a horizon: ``round(horizon_s * fps) - 1``.

    Args:
        horizon_s: horizon in seconds (> 0).
        fps: frame rate in Hz (> 0).

    Returns:
        The frame index (may be out of range for a given T_p; callers check).
    """
    if not (math.isfinite(horizon_s) and math.isfinite(fps)) or horizon_s <= 0 or fps <= 0:
        raise ValueError(f"horizon_s ({horizon_s}) and fps ({fps}) must be finite and > 0")
    return int(round(horizon_s * fps)) - 1


def horizon_errors(
    pred: Tensor,
    gt: Tensor,
    fps: float,
    horizons_s: Sequence[float] = (0.5, 1.0, 1.5, 2.0),
) -> dict[str, Tensor]:
    """Compute per-window best/median/worst flattened-pose distance at fixed time horizons.

    Args:
        pred: (B, S, T_p, J, 3) S predicted futures per window.
        gt: (B, T_p, J, 3) the true future of each window.
        fps: frame rate of the predictions in Hz.
        horizons_s: horizons in seconds; each must map to a frame ``round(h * fps) - 1`` in
            ``[0, T_p)`` and no two may map to the same key.

    Returns:
        Dict of (B,) tensors keyed ``fde_<h>s_best``, ``fde_<h>s_median``, ``fde_<h>s_worst``
        (see :func:`horizon_key`); min / lower median / max over samples of ``d_t`` at that
        frame. Average over windows for the reported number.

    Raises:
        ValueError: on a wrong shape, a non-finite value or a horizon outside the prediction.
    """
    gt = _check_pred_gt(pred, gt)
    Tp = pred.shape[2]
    frames = []
    for h in horizons_s:
        t = horizon_frame(h, fps)
        if not 0 <= t < Tp:
            raise ValueError(
                f"horizon {h}s at {fps} Hz is frame {t + 1}, outside the T_p = {Tp} predicted"
            )
        frames.append(t)
    names = [f"{h:g}" for h in horizons_s]
    if len(set(names)) != len(names):
        raise ValueError(f"horizons_s has duplicate entries: {list(horizons_s)}")
    if not frames:
        return {}
    idx = torch.tensor(frames, device=pred.device)
    d = frame_distances(pred.index_select(2, idx), gt[:, None].index_select(2, idx))  # (B, S, H)
    d = d.transpose(1, 2)  # (B, H, S)
    stats = _reduce_samples(d, "x")  # each (B, H)
    return {
        horizon_key(h, s): stats[f"x_{s}"][:, i] for i, h in enumerate(horizons_s) for s in STATS
    }
