"""Time signals built from minimum-jerk moves, rendered for all frames at once.

A :class:`Track` is the superposition model of Flash & Hogan (1985): its value is
``x(t) = x_0 + sum_k (g_k - g_{k-1}) s((t - t_k) / d_k) + sum_k c_k b((t - t_k) / d_k)`` with the
minimum-jerk profile ``s(u) = 10u^3 - 15u^4 + 6u^5`` and a via-point bump
``b(u) = 64 u^3 (1 - u)^3`` (zero position, velocity and acceleration at both ends, peak 1 at
u = 1/2) that curves a path sideways by ``c_k``. Moves that overlap blend smoothly, which is how a
reach that is interrupted by a retraction looks. Oscillations (unscrewing, tugging) are added on
top
with smooth on/off ramps.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile ``s(u)``, 0 at u <= 0 and 1 at u >= 1."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def via_bump(u: np.ndarray) -> np.ndarray:
    """Bump ``64 u^3 (1-u)^3``: zero with two zero derivatives at both ends, 1 at u = 1/2."""
    u = np.clip(u, 0.0, 1.0)
    return 64.0 * u**3 * (1.0 - u) ** 3


class Track:
    """A D-dimensional signal made of minimum-jerk moves and oscillations.

    Args:
        init: (D,) value before the first move.
    """

    def __init__(self, init: np.ndarray | float):
        self.init = np.atleast_1d(np.asarray(init, dtype=np.float64)).copy()
        self.last = self.init.copy()
        self._moves: list[tuple[float, float, np.ndarray, np.ndarray | None]] = []
        self._osc: list[tuple[float, float, np.ndarray, np.ndarray, float, float]] = []

    def move(
        self, t0: float, dur: float, target: np.ndarray | float, bump: np.ndarray | None = None
    ) -> float:
        """Move from the previous goal to ``target`` over ``[t0, t0 + dur]``; return the end."""
        target = np.atleast_1d(np.asarray(target, dtype=np.float64))
        dur = max(float(dur), 1e-3)
        self._moves.append((float(t0), dur, target - self.last, bump))
        self.last = target.copy()
        return t0 + dur

    def oscillate(
        self, t0: float, t1: float, u: np.ndarray, v: np.ndarray, freq: float, ramp: float = 0.15
    ) -> None:
        """Add ``u sin(wt) + v (1 - cos(wt))`` on ``[t0, t1]`` with minimum-jerk ramps."""
        if t1 > t0:
            self._osc.append(
                (
                    float(t0),
                    float(t1),
                    np.asarray(u, float),
                    np.asarray(v, float),
                    float(freq),
                    float(ramp),
                )
            )

    def render(self, n_frames: int, fps: float) -> np.ndarray:
        """Sample the track at frames ``0 .. n_frames - 1``.

        Returns:
            (n_frames, D) float64 values.
        """
        D = self.init.shape[0]
        out = np.zeros((n_frames, D))
        steps = np.zeros((n_frames + 1, D))  # a move's full delta applies from its end frame on
        for t0, dur, delta, bump in self._moves:
            i0 = min(max(math.ceil(t0 * fps), 0), n_frames)
            i1 = min(max(math.ceil((t0 + dur) * fps), 0), n_frames)
            if i1 > i0:
                u = (np.arange(i0, i1) / fps - t0) / dur  # (n,)
                out[i0:i1] += delta * min_jerk(u)[:, None]
                if bump is not None:
                    out[i0:i1] += np.asarray(bump) * via_bump(u)[:, None]
            steps[i1] += delta
        out += np.cumsum(steps, axis=0)[:n_frames]
        for t0, t1, u_vec, v_vec, freq, ramp in self._osc:
            i0 = min(max(math.ceil(t0 * fps), 0), n_frames)
            i1 = min(max(math.ceil(t1 * fps), 0), n_frames)
            if i1 <= i0:
                continue
            t = np.arange(i0, i1) / fps - t0
            env = min_jerk(t / ramp) * min_jerk((t1 - t0 - t) / ramp)  # (n,)
            w = 2.0 * math.pi * freq * t
            out[i0:i1] += env[:, None] * (
                np.sin(w)[:, None] * u_vec + (1 - np.cos(w))[:, None] * v_vec
            )
        return self.init + out


def smooth_noise(
    n_frames: int, dim: int, sigma_frames: float, std: float, rng: np.random.Generator
) -> np.ndarray:
    """Gaussian-filtered white noise rescaled to a per-coordinate standard deviation ``std``.

    Returns:
        (n_frames, dim) float64.
    """
    white = rng.standard_normal((n_frames, dim))
    if sigma_frames > 0:
        white = gaussian_filter1d(white, sigma_frames, axis=0, mode="reflect")
        # Variance of filtered unit white noise is 1 / (2 sqrt(pi) sigma); rescale analytically so
        # short trials are not renormalised by their own sample std.
        white /= math.sqrt(1.0 / (2.0 * math.sqrt(math.pi) * sigma_frames))
    return std * white
