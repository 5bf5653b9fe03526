"""Error-vs-horizon plot, the truth's rank histograms and the learning curves of run groups.

Uses ``matplotlib.figure.Figure`` directly (no pyplot, so no global figure state and no backend
switch: ``savefig`` renders with Agg).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from prediflow.report.curves import REFINER_METRIC, CurveEntry
from prediflow.report.runs import RunGroup
from prediflow.report.tables import (
    METRIC_LABELS,
    METRICS,
    Getter,
    horizon_keys,
    rank_hist_values,
    unit_label,
)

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
        ax.set_ylabel(f"{METRIC_LABELS.get(metric, metric)} ({unit_label(metric)})")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7, loc="upper left")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=120)
    return out_path


def _baseline_getter(group: RunGroup, split: str) -> Getter:
    """The predictor-alone numbers of a refiner run (``baselines.predictor``; val is nested)."""
    prefix = "baselines/predictor/" + ("" if split == "test" else f"{split}/")
    return lambda key: group.get(prefix + key)


def plot_rank_histogram(
    groups: Sequence[RunGroup], out_path: str | Path, split: str = "test", n_cols: int = 4
) -> Path | None:
    """Plot the truth's rank histogram of every run group, one panel each.

    Bars are the run's histogram as a density (share x number of bins, so a calibrated run is
    flat at 1, the dashed line); the black step line is the predictor alone (its
    ``baselines.predictor`` block) where the run has one. Mass on the right means the truth
    lies farther from the centre than the samples (too narrow or biased), on the left closer
    (too wide); see :mod:`prediflow.metrics.calibration`.

    Args:
        groups: run groups with ``<split>/rank_hist_<j>`` keys.
        out_path: the PNG to write.
        split: ``test`` or ``val``.
        n_cols: panels per row.

    Returns:
        ``out_path``, or None (nothing written) if no group reports a rank histogram.
    """
    data = []
    for g in groups:
        hist = rank_hist_values(lambda key, g=g: g.get(f"{split}/{key}"))
        if hist is None:
            continue
        base = None
        if str(g.config.get("refiner") or "none").lower() != "none":
            base = rank_hist_values(_baseline_getter(g, split))
        data.append((g, hist, base))
    if not data:
        log.info("no rank_hist keys in %s metrics; rank histogram plot skipped", split)
        return None
    n_cols = max(1, min(n_cols, len(data)))
    n_rows = -(-len(data) // n_cols)
    fig = Figure(figsize=(3.2 * n_cols, 2.6 * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False).ravel()
    for ax, (g, hist, base) in zip(axes, data, strict=False):
        n = len(hist)
        total = sum(hist) or 1.0
        centres = [(j + 0.5) / n for j in range(n)]
        ax.bar(centres, [n * v / total for v in hist], width=1.0 / n, color="C0", alpha=0.7)
        if base is not None and len(base) == n:
            btotal = sum(base) or 1.0
            edges = [j / n for j in range(n + 1)]
            ax.stairs(
                [n * v / btotal for v in base],
                edges,
                color="black",
                lw=1.2,
                label="predictor alone",
            )
            ax.legend(fontsize=6, loc="upper left")
        ax.axhline(1.0, color="0.3", ls="--", lw=0.8)
        cov = g.get(f"{split}/coverage")
        tag = "" if cov is None else f" (cov. {cov.mean:.2f})"
        ax.set_title(f"{g.name}{tag}", fontsize=7)
        ax.set_xlim(0.0, 1.0)
        ax.set_xlabel("rank of the truth (0 = central, 1 = outside)", fontsize=7)
        ax.set_ylabel("density", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes[len(data) :]:
        ax.set_visible(False)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=120)
    return out_path


CURVE_LABELS = {
    REFINER_METRIC: "val median ADE (whole-pose L2, m)",
    "val/loss": "val loss (predictor's training loss)",
}


def plot_learning_curves(entries: Sequence[CurveEntry], out_path: str | Path) -> Path | None:
    """Plot every run's validation curve, one panel per metric, one line per run.

    x is optimiser steps taken, y the metric the run is judged on (val median whole-pose ADE in
    m for refiner runs, val loss for predictor runs). The grey span is the plateau window (the last
    quarter of training; one span per distinct run length); a star marks where a run at its
    plateau flattened (``plateau_step``), a cross the last point of a run still improving.

    Args:
        entries: the runs (:func:`prediflow.report.curves.learning_curves`).
        out_path: the PNG to write.

    Returns:
        ``out_path``, or None (nothing written) if no run has a curve.
    """
    drawn = [e for e in entries if e.curve is not None and e.curve.steps]
    if not drawn:
        log.info("no run has a validation curve in a CSV log; learning curves skipped")
        return None
    metrics = sorted({e.curve.metric for e in drawn}, key=lambda m: (m != REFINER_METRIC, m))
    most = max(sum(e.curve.metric == m for e in drawn) for m in metrics)
    fig = Figure(figsize=(6.0 * len(metrics), 3.6 + 0.17 * most), layout="constrained")
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    for ax, metric in zip(axes, metrics, strict=True):
        mine = [e for e in drawn if e.curve.metric == metric]
        windows = {tuple(e.verdict["window_steps"]) for e in mine if e.verdict.get("window_steps")}
        for start, end in windows:  # runs of one length share their window: shade it once
            ax.axvspan(start, end, color="0.5", alpha=0.12, lw=0)
        for i, entry in enumerate(mine):
            color, ls = f"C{i % 10}", ("-", "--", ":", "-.")[i // 10 % 4]
            _draw_curve(ax, entry, color, ls)
        ax.set_xlabel("optimiser steps")
        ax.set_ylabel(CURVE_LABELS.get(metric, metric))
        ax.set_title(f"{metric}: grey = last quarter, star = plateau, X = no plateau", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=120)
    return out_path


def _draw_curve(ax: Axes, entry: CurveEntry, color: str, ls: str) -> None:
    """One run's line and its verdict marker."""
    curve, verdict = entry.curve, entry.verdict
    x, y = curve.steps, curve.values
    if verdict.get("plateau"):
        tag = f"plateau from step {verdict.get('plateau_step'):g}"
    elif verdict.get("reason"):
        tag = "undecided"
    else:
        tag = f"still improving ({100 * (verdict.get('rel_change') or 0.0):+.1f} %)"
    ax.plot(x, y, ls, color=color, marker="o", ms=3, label=f"{entry.label}: {tag}")
    at = verdict.get("plateau_step") if verdict.get("plateau") else None
    if at is not None and at in x:
        ax.plot([at], [y[x.index(at)]], "*", color=color, ms=12, mec="black", mew=0.6)
    elif not verdict.get("plateau"):
        ax.plot([x[-1]], [y[-1]], "X", color=color, ms=8, mec="black", mew=0.6)
