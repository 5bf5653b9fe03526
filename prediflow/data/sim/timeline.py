"""The event labels of a simulated trial: what happens when, and who started it."""

from __future__ import annotations

import numpy as np

EVENT_NAMES = ("idle", "manipulate", "wait", "avoid", "assist", "handover_h2r", "handover_r2h")
# Painting order: a later (more interactive) label overrides an earlier one on shared frames.
_PRIORITY = {name: i for i, name in enumerate(EVENT_NAMES)}


class Timeline:
    """Labelled time spans of one trial (seconds) and the log of its interactions.

    Attributes:
        labels: ``(t0, t1, name)`` spans, in the order they were marked.
        segments: one ``{"label", "t0", "t1", "initiator"}`` record per interaction.
    """

    def __init__(self) -> None:
        self.labels: list[tuple[float, float, str]] = []
        self.segments: list[dict] = []

    def label(self, t0: float, t1: float, name: str, initiator: str | None = None) -> None:
        """Mark ``[t0, t1)`` with an event; interactions are also logged with their initiator."""
        if t1 <= t0:
            return
        self.labels.append((t0, t1, name))
        if initiator is not None:
            self.segments.append(
                {"label": name, "t0": round(t0, 3), "t1": round(t1, 3), "initiator": initiator}
            )

    def events(self, n_frames: int, fps: float) -> np.ndarray:
        """(T,) int64 labels painted in priority order over ``idle``."""
        ev = np.zeros(n_frames, dtype=np.int64)
        for t0, t1, name in sorted(self.labels, key=lambda x: _PRIORITY[x[2]]):
            i0, i1 = int(np.ceil(t0 * fps)), int(np.ceil(t1 * fps))
            ev[max(i0, 0) : max(min(i1, n_frames), 0)] = _PRIORITY[name]
        return ev
