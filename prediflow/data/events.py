"""Which interaction happens in a predicted window (for per-event-type evaluation)."""

from __future__ import annotations

import numpy as np

#: Event labels from most to least interactive; a window is labelled by the first one that
#: covers at least ``min_frames`` of its predicted frames. Labels not listed rank last.
PRIORITY = ("handover_r2h", "handover_h2r", "assist", "avoid", "wait", "manipulate", "idle")


def window_group(events: np.ndarray, event_names: tuple[str, ...], min_frames: int = 15) -> str:
    """Label one window by the most interactive event in its predicted frames.

    Args:
        events: (T_p,) int labels of the predicted frames.
        event_names: label vocabulary.
        min_frames: frames an event must cover to count (15 = 0.25 s at 60 Hz), so a label
            touched for one frame at the window's edge does not define the window.

    Returns:
        The chosen label name; the majority label if none reaches ``min_frames``.
    """
    counts = np.bincount(events, minlength=len(event_names))
    rank = {name: i for i, name in enumerate(PRIORITY)}
    present = [i for i in np.flatnonzero(counts >= min_frames)]
    if not present:
        return event_names[int(counts.argmax())]
    best = min(present, key=lambda i: (rank.get(event_names[i], len(PRIORITY)), -counts[i]))
    return event_names[best]
