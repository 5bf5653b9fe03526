"""Window indices over trials: lengths in seconds, splits by trial, never straddling two trials."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prediflow.data.trial import Trial


@dataclass(frozen=True)
class WindowSpec:
    """Observed and predicted lengths of one window, in frames at a given fps."""

    t_obs: int
    t_pred: int

    @property
    def total(self) -> int:
        """T = T_o + T_p."""
        return self.t_obs + self.t_pred

    @classmethod
    def from_seconds(cls, obs_s: float, pred_s: float, fps: float) -> WindowSpec:
        """Convert seconds to frames (rounded); 0.5 s / 2 s at 60 Hz gives 30 / 120."""
        t_obs, t_pred = int(round(obs_s * fps)), int(round(pred_s * fps))
        if t_obs < 1 or t_pred < 1:
            raise ValueError(f"window of {obs_s}s + {pred_s}s at {fps} Hz has no frames")
        return cls(t_obs, t_pred)


def window_starts(n_frames: int, window: int, stride: int) -> np.ndarray:
    """Start frames of every full window of ``window`` frames at ``stride``.

    Unlike DLow's ``range(0, T - window, stride)`` the last valid start ``T - window`` is
    included when it falls on the stride grid (DLow's off-by-one, docs/design.md §6).

    Returns:
        (W,) int64 starts; empty if the trial is shorter than one window.
    """
    if window < 1 or stride < 1:
        raise ValueError(f"window ({window}) and stride ({stride}) must be >= 1")
    if n_frames < window:
        return np.zeros(0, dtype=np.int64)
    return np.arange(0, n_frames - window + 1, stride, dtype=np.int64)


def fixed_windows(trials: list[Trial], window: int, stride: int) -> np.ndarray:
    """All (trial index, start) pairs at a fixed stride.

    Returns:
        (W, 2) int64 array of ``[trial_index, start]``.
    """
    rows = [
        np.stack([np.full_like(s, i), s], axis=1)
        for i, t in enumerate(trials)
        if len(s := window_starts(t.n_frames, window, stride))
    ]
    return np.concatenate(rows) if rows else np.zeros((0, 2), dtype=np.int64)


def evenly_kept(windows: np.ndarray, max_windows: int | None) -> np.ndarray:
    """At most ``max_windows`` of ``windows`` (W, ...), evenly spaced, first and last kept.

    The evaluation's subsampling of a split (``data.max_eval_windows``); None keeps all.
    """
    if max_windows is None or len(windows) <= max_windows:
        return windows
    keep = np.linspace(0, len(windows) - 1, max_windows).round().astype(int)
    return windows[np.unique(keep)]


def random_windows(
    trials: list[Trial], window: int, n: int, rng: np.random.Generator
) -> np.ndarray:
    """Draw ``n`` windows uniformly over all valid start positions of all trials.

    Every valid window has equal probability (trials weighted by their number of windows).

    Returns:
        (n, 2) int64 array of ``[trial_index, start]``.
    """
    counts = np.array([max(t.n_frames - window + 1, 0) for t in trials], dtype=np.int64)
    total = int(counts.sum())
    if total == 0:
        raise ValueError(f"no trial is long enough for a window of {window} frames")
    flat = rng.integers(0, total, size=n)
    edges = np.cumsum(counts)
    trial_idx = np.searchsorted(edges, flat, side="right")
    start = flat - (edges[trial_idx] - counts[trial_idx])
    return np.stack([trial_idx, start], axis=1).astype(np.int64)
