"""Error-vs-horizon plot from the horizon keys of run groups.

Uses ``matplotlib.figure.Figure`` directly (no pyplot, so no global figure state and no backend
switch: ``savefig`` renders with Agg).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

from prediflow.report.runs import RunGroup
from prediflow.report.tables import METRIC_LABELS, METRICS, horizon_keys

log = logging.getLogger(__name__)


def plot_horizon(
    groups: Sequence[RunGroup],
    out_path: str | Path,
    split: str = "test",
    parts: Sequence[str] = ("median", "best"),
) -> Path | None:
    """Plot error vs prediction horizon, one panel per metric, one colour per run group.

    Median is drawn solid, best dashed, worst dotted; seeds' std is a shaded band.

    Args:
        groups: run groups with ``<split>/<metric>_<h>s_<part>`` keys.
        out_path: the PNG to write.
        split: ``test`` or ``val``.
        parts: which of ``best``, ``median``, ``worst`` to draw.

    Returns:
        ``out_path``, or None (nothing written) if no group reports horizon keys.
    """
    data = {g.name: horizon_keys(g, split) for g in groups}
    data = {name: h for name, h in data.items() if h}
    metrics = sorted(
        {m for h in data.values() for m, _ in h},
        key=lambda m: (METRICS.index(m) if m in METRICS else len(METRICS), m),
    )
    if not metrics:
        log.info("no horizon keys in %s metrics; horizon plot skipped", split)
        return None
    styles = {"median": "-", "best": "--", "worst": ":"}
    fig = Figure(figsize=(4.5 * len(metrics), 3.6), layout="constrained")
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    colors = [f"C{i % 10}" for i in range(len(data))]
    for ax, metric in zip(axes, metrics, strict=True):
        for color, (name, h) in zip(colors, data.items(), strict=True):
            hs = sorted(s for m, s in h if m == metric)
            for part in parts:
                pts = [(s, h[(metric, s)][part]) for s in hs if part in h[(metric, s)]]
                if not pts:
                    continue
                x = [s for s, _ in pts]
                y = [st.mean for _, st in pts]
                ax.plot(
                    x,
                    y,
                    styles.get(part, "-"),
                    color=color,
                    marker="o",
                    ms=3,
                    label=f"{name} ({part})",
                )
                if any(st.n > 1 for _, st in pts):
                    ax.fill_between(
                        x,
                        [st.mean - st.std for _, st in pts],
                        [st.mean + st.std for _, st in pts],
                        color=color,
                        alpha=0.15,
                    )
        ax.set_xlabel("horizon (s)")
        ax.set_ylabel(f"{METRIC_LABELS.get(metric, metric)} (m)")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7, loc="upper left")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=120)
    return out_path
