"""Frame-rate conversion of a time series by linear interpolation (pure NumPy, no torch).

The input frame ``i`` sits at time ``i / fps_in``, so the recording spans
``[0, (T - 1) / fps_in]``. The output frame ``k`` is sampled at ``t_k = k / fps_out`` for every
``t_k`` inside that span, i.e. ``T' = floor((T - 1) fps_out / fps_in) + 1`` frames::

    x'[k] = (1 - a) x[i] + a x[i + 1],   i = floor(t_k fps_in),  a = t_k fps_in - i

For an integer downsampling ratio (120 -> 60 Hz) every ``t_k fps_in`` is an integer, ``a = 0``,
and the result is exactly ``x[::2]``. Upsampling 30 -> 60 Hz gives ``2T - 1`` frames; the inserted
frames are midpoints and carry no new information (label such results "upsampled").
"""

from __future__ import annotations

import math

import numpy as np

# Sample positions within this distance of an integer frame index are snapped to it, so that
# exact-ratio resampling copies frames bit for bit despite float rounding of k * fps_in / fps_out.
_SNAP = 1e-9


def n_resampled(n_frames: int, fps_in: float, fps_out: float) -> int:
    """Number of output frames ``T'`` that :func:`resample` produces.

    Args:
        n_frames: T, input frames (>= 1).
        fps_in: input frame rate in Hz (> 0).
        fps_out: output frame rate in Hz (> 0).

    Returns:
        ``floor((T - 1) fps_out / fps_in) + 1``.
    """
    return int(math.floor((n_frames - 1) * fps_out / fps_in + _SNAP)) + 1


def resample(x: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Resample the first (time) axis of ``x`` from ``fps_in`` to ``fps_out`` Hz.

    Args:
        x: (T, ...) array sampled at ``fps_in``; T >= 2.
        fps_in: input frame rate in Hz (> 0).
        fps_out: output frame rate in Hz (> 0).

    Returns:
        (T', ...) array with ``T' = floor((T - 1) fps_out / fps_in) + 1``. Floating inputs keep
        their dtype; other inputs are returned as float64. Equal rates return a copy of ``x``.

    Raises:
        ValueError: if a rate is not a positive finite number or ``x`` has fewer than 2 frames.
    """
    for name, fps in (("fps_in", fps_in), ("fps_out", fps_out)):
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"resample: {name} must be a positive finite number, got {fps}")
    x = np.asarray(x)
    if x.ndim < 1 or x.shape[0] < 2:
        raise ValueError(f"resample: x must be (T, ...) with T >= 2 frames, got shape {x.shape}")
    out_dtype = x.dtype if np.issubdtype(x.dtype, np.floating) else np.dtype(np.float64)
    if fps_in == fps_out:
        return x.astype(out_dtype, copy=True)

    T = x.shape[0]
    n_out = n_resampled(T, fps_in, fps_out)
    # Position of output frame k on the input frame grid: t_k * fps_in = k * fps_in / fps_out.
    pos = np.arange(n_out, dtype=np.float64) * fps_in / fps_out  # (T',)
    nearest = np.rint(pos)
    pos = np.where(np.abs(pos - nearest) < _SNAP, nearest, pos)
    pos = np.clip(pos, 0.0, T - 1)
    i0 = np.minimum(np.floor(pos).astype(np.int64), T - 2)  # (T',), so that i0 + 1 is valid
    a = pos - i0  # (T',) in [0, 1]; a == 1 only at the last input frame
    a = a.reshape((n_out,) + (1,) * (x.ndim - 1))  # broadcast over the trailing axes
    xf = x.astype(np.float64, copy=False)
    out = (1.0 - a) * xf[i0] + a * xf[i0 + 1]  # (T', ...)
    return out.astype(out_dtype, copy=False)
