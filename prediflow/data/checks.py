"""Data checks of a dataset's streams (run by ``python -m prediflow.data.describe``).

Pure functions on one (T, J, 3) stream (:func:`check_stream`), run on every trial's human and,
when present, on its robot / partner stream (:func:`check_trials`); the thresholds are the module
constants, and every report prints them:

- **velocity outliers**: frame steps in which some joint moves faster than ``MAX_SPEED`` m/s
  (``||x_{t+1,j} - x_{t,j}|| * fps``), far above the joint speeds of walking or reaching;
- **tracking glitches**: repeated frames (every joint within ``FROZEN_TOL`` m of the previous
  frame) and the longest frozen run, joints with a non-finite coordinate or exactly at the
  origin (a tracker's "lost" value; a joint there in every frame, such as a robot's base, is a
  fixed point and counted apart), and spikes: interior frames where a joint lies more than
  ``SPIKE_M`` m from the midpoint of its two neighbours (a one-frame jump out and back);
- **units**: the body extent (median over frames of the largest distance between two joints)
  must lie in ``METRE_EXTENT`` for metres (a person is 0.3-3 m across; centimetres or
  millimetres give 100 or 1000 times that), and the bone lengths' std over time (rigid bones:
  tracking noise of a few mm to cm).

An upsampled trial (``meta["upsampled"]``, e.g. the 30 Hz handovers read at 60 Hz) is checked
at its recorded rate, on its original frames (``x[::k]`` for an integer ratio ``k``), because
the interpolated midpoints would halve every spike and count a repeated frame twice.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

# Thresholds of the data checks (stated in every report and in docs/data.md).
MAX_SPEED = 10.0  # m/s: a joint faster than this between two frames is an outlier
SPIKE_M = 0.1  # m: a joint this far from the midpoint of its neighbours is a spike
FROZEN_TOL = 1e-6  # m: a frame whose every joint moved less than this repeats the previous one
METRE_EXTENT = (0.3, 3.0)  # m: the body extent of a person recorded in metres
EXTENT_FRAMES = 200  # frames per trial (evenly spaced) for the body extent


def _check_stream_shape(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"expected a (T, J, 3) stream, got shape {x.shape}")
    return x


def _finite_max(a: np.ndarray) -> tuple[float, tuple[int, ...] | None]:
    """The largest finite value of ``a`` and its index, or ``(0.0, None)`` without any."""
    a = np.where(np.isfinite(a), a, -np.inf)
    if a.size == 0 or not np.isfinite(a.max()):
        return 0.0, None
    idx = np.unravel_index(int(np.argmax(a)), a.shape)
    return float(a[idx]), tuple(int(i) for i in idx)


def joint_speeds(x: np.ndarray, fps: float) -> np.ndarray:
    """Speed of every joint between consecutive frames.

    Args:
        x: (T, J, 3) positions in metres.
        fps: frame rate in Hz.

    Returns:
        (T - 1, J) speeds ``||x_{t+1,j} - x_{t,j}|| * fps`` in m/s (NaN where a coordinate is).
    """
    x = _check_stream_shape(x)
    return np.linalg.norm(np.diff(x, axis=0), axis=-1) * float(fps)  # (T - 1, J)


def velocity_outliers(x: np.ndarray, fps: float, max_speed: float = MAX_SPEED) -> dict[str, Any]:
    """Count the frame steps in which some joint moves faster than ``max_speed``.

    Args:
        x: (T, J, 3) positions in metres.
        fps: frame rate in Hz.
        max_speed: threshold in m/s (strict: a joint at exactly ``max_speed`` is no outlier).

    Returns:
        ``{"steps": T - 1, "outliers": steps with a joint above the threshold, "peak_speed":
        the largest finite joint speed (m/s), "peak_joint": its joint index or None}``.
    """
    v = joint_speeds(x, fps)  # (T - 1, J)
    peak, idx = _finite_max(v)
    return {
        "steps": int(v.shape[0]),
        "outliers": int((v > max_speed).any(axis=1).sum()),  # NaN compares False
        "peak_speed": peak,
        "peak_joint": None if idx is None else idx[1],
    }


def frozen_frames(x: np.ndarray, tol: float = FROZEN_TOL) -> dict[str, int]:
    """Count the frames that repeat the previous pose, and the longest frozen run.

    Args:
        x: (T, J, 3) positions in metres.
        tol: a frame repeats the previous one when every joint moved less than ``tol`` metres.

    Returns:
        ``{"repeated": frames t >= 1 that repeat frame t - 1, "longest_run": the most
        consecutive equal poses (1 when nothing repeats, 0 for an empty stream)}``.
    """
    x = _check_stream_shape(x)
    if x.shape[0] == 0:
        return {"repeated": 0, "longest_run": 0}
    same = (np.linalg.norm(np.diff(x, axis=0), axis=-1) < tol).all(axis=1)  # (T - 1,)
    longest = run = 0
    for s in same:
        run = run + 1 if s else 0
        longest = max(longest, run)
    return {"repeated": int(same.sum()), "longest_run": longest + 1}


def invalid_joints(x: np.ndarray) -> dict[str, int]:
    """Count the (frame, joint) entries that are not finite or sit exactly at the origin.

    Many trackers write the origin for a joint they lost. A joint at the origin in *every*
    frame is a fixed point instead (a robot's base, the root of root-centred data): it is
    counted in ``fixed_at_origin``, not as lost.

    Args:
        x: (T, J, 3) positions.

    Returns:
        ``{"nonfinite": entries with a NaN or inf coordinate, "zero": entries equal to
        (0, 0, 0) of joints that are elsewhere in some frame, "fixed_at_origin": joints at the
        origin in every frame}``.
    """
    x = _check_stream_shape(x)
    at_origin = (x == 0.0).all(axis=-1)  # (T, J)
    fixed = at_origin.all(axis=0) if x.shape[0] else np.zeros(x.shape[1], dtype=bool)  # (J,)
    return {
        "nonfinite": int((~np.isfinite(x)).any(axis=-1).sum()),
        "zero": int(at_origin[:, ~fixed].sum()),
        "fixed_at_origin": int(fixed.sum()),
    }


def spikes(x: np.ndarray, spike_m: float = SPIKE_M) -> int:
    """Count the interior frames in which some joint jumps out of line with its neighbours.

    Args:
        x: (T, J, 3) positions in metres.
        spike_m: a joint farther than this (metres, strict) from the midpoint of its positions
            in the previous and the next frame makes the frame a spike.

    Returns:
        The number of spike frames among frames ``1 .. T - 2``.
    """
    x = _check_stream_shape(x)
    if x.shape[0] < 3:
        return 0
    dev = np.linalg.norm(x[1:-1] - 0.5 * (x[:-2] + x[2:]), axis=-1)  # (T - 2, J)
    return int((dev > spike_m).any(axis=1).sum())


def body_extent(x: np.ndarray, max_frames: int = EXTENT_FRAMES) -> float:
    """Median over frames of the largest distance between two joints (metres if in metres).

    Args:
        x: (T, J, 3) positions.
        max_frames: use at most this many evenly spaced frames.

    Returns:
        The median extent, NaN for an empty stream or one with no finite frame.
    """
    x = _check_stream_shape(x)
    if x.shape[0] == 0:
        return float("nan")
    idx = np.unique(np.linspace(0, x.shape[0] - 1, min(max_frames, x.shape[0])).astype(int))
    f = x[idx]  # (F, J, 3)
    d = np.linalg.norm(f[:, :, None] - f[:, None], axis=-1)  # (F, J, J)
    ext = d.reshape(len(idx), -1).max(axis=1)  # (F,), NaN if a joint is NaN
    ext = ext[np.isfinite(ext)]
    return float(np.median(ext)) if ext.size else float("nan")


def unit_verdict(extent: float, metre_range: tuple[float, float] = METRE_EXTENT) -> str:
    """Name the unit a body extent suggests: ``"metres"``, ``"centimetres?"``, ``"millimetres?"``.

    Args:
        extent: a body extent (:func:`body_extent`) in the data's units.
        metre_range: the extents accepted as metres.

    Returns:
        ``"metres"`` inside ``metre_range``, ``"centimetres?"`` / ``"millimetres?"`` inside 100 /
        1000 times it, else ``"unknown"`` (NaN included).
    """
    lo, hi = metre_range
    for scale, name in ((1.0, "metres"), (100.0, "centimetres?"), (1000.0, "millimetres?")):
        if lo * scale <= extent <= hi * scale:
            return name
    return "unknown"


def bone_lengths(x: np.ndarray, parents: Sequence[int]) -> np.ndarray:
    """Length of every bone (joint to parent) in every frame.

    Args:
        x: (T, J, 3) positions.
        parents: J parent indices, -1 for a root.

    Returns:
        (T, B) lengths, one column per joint with a parent, in joint order.
    """
    x = _check_stream_shape(x)
    if len(parents) != x.shape[1]:
        raise ValueError(f"parents names {len(parents)} joints, the stream has {x.shape[1]}")
    child = np.array([j for j, p in enumerate(parents) if p >= 0], dtype=int)
    parent = np.array([parents[j] for j in child], dtype=int)
    return np.linalg.norm(x[:, child] - x[:, parent], axis=-1)  # (T, B)


def recorded_rate(x: np.ndarray, fps: float, meta: Mapping[str, Any]) -> tuple[np.ndarray, float]:
    """The original frames of an upsampled stream and their rate (the stream itself otherwise).

    Args:
        x: (T, ...) a stream at ``fps``.
        fps: its frame rate in Hz.
        meta: the trial's ``meta``; ``upsampled`` and ``source_fps`` are read.

    Returns:
        ``(x[::k], source_fps)`` when the trial was upsampled by an integer ratio ``k`` that
        fits its length (linear upsampling keeps every k-th frame), else ``(x, fps)``.
    """
    src = meta.get("source_fps")
    if not meta.get("upsampled") or not isinstance(src, int | float) or not src > 0:
        return x, fps
    k = fps / float(src)
    if abs(k - round(k)) > 1e-9 or round(k) < 2 or (x.shape[0] - 1) % round(k):
        return x, fps
    return x[:: round(k)], float(src)


def check_stream(
    x: np.ndarray,
    fps: float,
    parents: Sequence[int] | None = None,
    max_speed: float = MAX_SPEED,
    spike_m: float = SPIKE_M,
) -> dict[str, Any]:
    """Run every data check on one (T, J, 3) stream.

    Args:
        x: (T, J, 3) positions in metres.
        fps: frame rate in Hz.
        parents: J parent indices for the bone checks (``None``: skipped, e.g. a robot).
        max_speed: velocity threshold in m/s.
        spike_m: spike threshold in metres.

    Returns:
        The keys of :func:`velocity_outliers`, :func:`frozen_frames` and
        :func:`invalid_joints`, ``spikes``, ``extent_m`` and, with ``parents``, ``bone_std_m``
        (a list: each bone's std over the finite frames, metres).
    """
    out: dict[str, Any] = {"frames": int(np.shape(x)[0])}
    out |= velocity_outliers(x, fps, max_speed)
    out |= frozen_frames(x)
    out |= invalid_joints(x)
    out["spikes"] = spikes(x, spike_m)
    out["extent_m"] = body_extent(x)
    if parents is not None:
        lengths = bone_lengths(x, parents)  # (T, B)
        ok = np.isfinite(lengths).all(axis=1)
        std = lengths[ok].std(axis=0) if ok.any() else np.full(lengths.shape[1], np.nan)
        out["bone_std_m"] = [float(v) for v in std]
    return out


def check_trials(
    trials: Sequence[Any],
    stream: str = "human",
    max_speed: float = MAX_SPEED,
    spike_m: float = SPIKE_M,
) -> dict[str, Any] | None:
    """Run :func:`check_stream` on one stream of every trial and sum the results up.

    Args:
        trials: :class:`~prediflow.data.trial.Trial` objects.
        stream: ``"human"`` (bone checks with the skeleton's parents) or ``"robot"`` (the robot
            or partner slot; no bone checks).
        max_speed: velocity threshold in m/s.
        spike_m: spike threshold in metres.

    Returns:
        Totals (``steps``, ``outliers``, ``repeated``, ``nonfinite``, ``zero``, ``spikes``), the
        peak speed with its joint name and trial, the longest frozen run, the extents
        (``extent_m``: min / median / max over trials) and ``units``, the trials whose extent
        is off the metre range, the bone-length std (median and max over bones of the median
        over trials, with the worst bone's child joint), the rates checked at, and the
        ``worst_trials`` (up to 3, by outliers + spikes), and for the robot stream its
        ``robot_names``; ``None`` when no trial has the stream.
    """
    rows = []
    for t in trials:
        x = t.human if stream == "human" else t.robot
        if x is None:
            continue
        x, fps = recorded_rate(x, t.fps, t.meta)
        parents = t.skeleton.parents if stream == "human" else None
        names = t.skeleton.joint_names if stream == "human" else t.keypoint_names
        rows.append((t, fps, names, check_stream(x, fps, parents, max_speed, spike_m)))
    if not rows:
        return None
    out: dict[str, Any] = {"max_speed": max_speed, "spike_m": spike_m, "trials": len(rows)}
    if stream != "human":
        out["robot_names"] = sorted({str(t.robot_name) for t, *_ in rows if t.robot_name})
    for key in ("frames", "steps", "outliers", "repeated", "nonfinite", "zero", "spikes"):
        out[key] = int(sum(r[key] for *_, r in rows))
    out["fixed_at_origin"] = max(r["fixed_at_origin"] for *_, r in rows)
    out["checked_fps"] = sorted({float(fps) for _, fps, _, _ in rows})
    out["longest_frozen_run"] = max(r["longest_run"] for *_, r in rows)
    t_peak, _, names, r_peak = max(rows, key=lambda row: row[3]["peak_speed"])
    j = r_peak["peak_joint"]
    out["peak_speed"] = r_peak["peak_speed"]
    out["peak_joint"] = None if j is None else (names[j] if names else str(j))
    out["peak_trial"] = t_peak.trial_id
    ext = np.array([r["extent_m"] for *_, r in rows])
    fin = ext[np.isfinite(ext)]
    out["extent_m"] = (
        {"min": float(fin.min()), "median": float(np.median(fin)), "max": float(fin.max())}
        if fin.size
        else None
    )
    out["units"] = unit_verdict(float(np.median(fin)) if fin.size else float("nan"))
    out["off_scale_trials"] = [
        t.trial_id for (t, *_), e in zip(rows, ext, strict=True) if unit_verdict(e) != "metres"
    ]
    if stream == "human":
        std = np.nanmedian(np.array([r["bone_std_m"] for *_, r in rows]), axis=0)  # (B,)
        parents = rows[0][0].skeleton.parents
        child = [j for j, p in enumerate(parents) if p >= 0]
        worst = int(np.nanargmax(std)) if np.isfinite(std).any() else None
        out["bone_std_m"] = {
            "median": float(np.nanmedian(std)) if worst is not None else None,
            "max": float(std[worst]) if worst is not None else None,
            "worst_bone": None if worst is None else rows[0][0].skeleton.joint_names[child[worst]],
        }
    bad = sorted(rows, key=lambda row: -(row[3]["outliers"] + row[3]["spikes"]))[:3]
    out["worst_trials"] = {
        t.trial_id: {"outliers": r["outliers"], "spikes": r["spikes"]}
        for t, *_, r in bad
        if r["outliers"] + r["spikes"] > 0
    }
    return out
