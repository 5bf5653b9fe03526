"""Handover phases derived from the recordings: approach, transfer, retreat (pure NumPy).

The handover set has no annotated phases, so they are derived from the geometry of each
recording (:func:`transfer_frame`, then :func:`phase_labels`):

1. The *transfer moment* is the first frame at which the receiver's nearer hand is closer to
   the object than the giver's nearer hand: the object changes hands. "Nearer hand" is the
   joint of :data:`HAND_JOINTS` (both wrists and both hands) closest to the object in that
   frame. When the object track is unusable (:func:`object_usable`: missing, not finite, or
   frozen) or the receiver's hand never gets nearer than the giver's, it is the frame at which
   the two people's nearer hands are closest to each other.
2. ``transfer`` is every frame within ``window_seconds`` of that moment (both ends included),
   ``approach`` every frame before and ``retreat`` every frame after. Frames are labelled by
   their time ``k / fps``, so the labels of a resampled stream follow the source recording.

Why not the frame where the receiver's hand is closest to the object: after the exchange the
receiver carries the object, so that distance stays small, and its minimum falls anywhere in
the retreat (often the last frame). docs/data.md ("Handover phases") has the measurements.

How a window is labelled from these frames (the per-event metrics ``group/<phase>/...``) is
:func:`prediflow.data.events.window_group`'s rule: none of :data:`PHASE_NAMES` is one of its
prioritised interaction labels, so a window takes the phase of most of its predicted frames.
"""

from __future__ import annotations

import math

import numpy as np

#: The label vocabulary of the ``events`` the handover reader attaches (``phases=true``).
PHASE_NAMES: tuple[str, ...] = ("approach", "transfer", "retreat")
#: BODY_34 LEFT_WRIST, LEFT_HAND, RIGHT_WRIST, RIGHT_HAND: the joints that may hold the object.
HAND_JOINTS: tuple[int, ...] = (7, 8, 14, 15)
#: An object track whose every coordinate spans less than this (metres) is frozen (lost).
MIN_OBJECT_TRAVEL = 0.05


def nearest_hand_distance(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Per frame, the distance from the nearest of :data:`HAND_JOINTS` to a point.

    Args:
        pose: (T, 34, 3) BODY_34 keypoints in metres.
        point: (T, 3) one point per frame, same frame and units.

    Returns:
        (T,) distances in metres.
    """
    hands = pose[:, list(HAND_JOINTS)]  # (T, H, 3)
    return np.linalg.norm(hands - point[:, None], axis=-1).min(axis=1)  # (T,)


def object_usable(obj: np.ndarray | None, n_frames: int) -> bool:
    """Whether an object track can locate the exchange.

    Args:
        obj: (T, 3) object positions in metres, or ``None`` when the recording has none.
        n_frames: T of the recording's skeletons.

    Returns:
        False if ``obj`` is missing, not (T, 3), not finite, or frozen (every coordinate spans
        less than :data:`MIN_OBJECT_TRAVEL`, as a lost track held at its last value does).
    """
    if obj is None or obj.shape != (n_frames, 3) or not np.isfinite(obj).all():
        return False
    return bool(np.ptp(obj, axis=0).max() >= MIN_OBJECT_TRAVEL)


def transfer_frame(
    receiver: np.ndarray, giver: np.ndarray, obj: np.ndarray | None
) -> tuple[int, str]:
    """The frame at which the object changes hands (the module docstring's rule 1).

    Args:
        receiver: (T, 34, 3) receiver keypoints.
        giver: (T, 34, 3) giver keypoints, same frame.
        obj: (T, 3) object positions, or ``None``.

    Returns:
        ``(frame, reference)``: the frame index, and ``"object"`` when it is the first frame
        with the receiver's nearer hand closer to the object than the giver's, or
        ``"hands"`` when it is the frame of the closest hands (no usable object, or no such
        frame).

    Raises:
        ValueError: if the skeletons are not (T, 34, 3) of one length T >= 1.
    """
    if receiver.ndim != 3 or receiver.shape[1:] != (34, 3) or giver.shape != receiver.shape:
        raise ValueError(
            f"transfer_frame: receiver and giver must both be (T, 34, 3), got "
            f"{receiver.shape} and {giver.shape}"
        )
    if receiver.shape[0] < 1:
        raise ValueError("transfer_frame: the recording has no frames")
    T = receiver.shape[0]
    if object_usable(obj, T):
        nearer = nearest_hand_distance(receiver, obj) < nearest_hand_distance(giver, obj)  # (T,)
        if nearer.any():
            return int(np.argmax(nearer)), "object"
    r = receiver[:, list(HAND_JOINTS)]  # (T, H, 3)
    g = giver[:, list(HAND_JOINTS)]  # (T, H, 3)
    gap = np.linalg.norm(r[:, :, None] - g[:, None], axis=-1).reshape(T, -1).min(axis=1)  # (T,)
    return int(np.argmin(gap)), "hands"


def phase_labels(
    n_frames: int, fps: float, transfer_s: float, window_seconds: float
) -> np.ndarray:
    """Per-frame phase labels around a transfer moment (the module docstring's rule 2).

    Frame ``k`` sits at ``t = k / fps``; it is ``transfer`` (1) when
    ``|t - transfer_s| <= window_seconds``, else ``approach`` (0) before and ``retreat`` (2)
    after.

    Args:
        n_frames: T, frames to label.
        fps: their frame rate in Hz.
        transfer_s: the transfer moment in seconds from the first frame.
        window_seconds: half-width W of the transfer phase in seconds (>= 0).

    Returns:
        (T,) int64 indices into :data:`PHASE_NAMES`.

    Raises:
        ValueError: on a negative or non-finite ``window_seconds``, a non-positive ``fps`` or
            a negative ``n_frames``.
    """
    if not (math.isfinite(window_seconds) and window_seconds >= 0):
        raise ValueError(f"phase window must be a finite number >= 0 s, got {window_seconds}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"phase_labels: fps must be > 0, got {fps}")
    if n_frames < 0:
        raise ValueError(f"phase_labels: n_frames must be >= 0, got {n_frames}")
    offset = np.arange(n_frames, dtype=np.float64) / fps - transfer_s  # (T,) seconds
    # The tolerance keeps a frame that lies exactly W away inside, despite float rounding.
    eps = 1e-9
    labels = np.where(offset < 0, 0, 2)
    labels[np.abs(offset) <= window_seconds + eps] = 1
    return labels.astype(np.int64)
