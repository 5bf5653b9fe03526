"""Error-vs-horizon plot, the truth's rank histograms and the learning curves of run groups.

The horizon and learning-curve figures have one panel per family of runs (its refiner kind),
one (colour, line style) per run and their legends outside the axes
(:mod:`prediflow.report.style`), so they read at their committed size. Uses
``matplotlib.figure.Figure`` directly (no pyplot, so no global figure state and no backend
switch: ``savefig`` renders with Agg).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from prediflow.report.breakdowns import horizon_keys, rank_hist_values
from prediflow.report.cells import METRIC_LABELS, METRICS, Getter, unit_label
from prediflow.report.curves import PREDICTOR_METRIC, REFINER_METRIC, CurveEntry
from prediflow.report.runs import RunGroup, Stat, predictor_name
from prediflow.report.style import (
    LINESTYLES,
    LineStyle,
    by_family,
    family_of,
    legend_outside,
    readable_ticks,
    run_styles,
    wrap,
)

log = logging.getLogger(__name__)


PART_TITLES = {"median": "median sample", "best": "best sample", "worst": "worst sample"}


def _baseline_horizon(group: RunGroup, split: str) -> dict[tuple[str, float], dict[str, Stat]]:
    """The in-run predictor-alone horizon values of a refiner group (``baselines.predictor``)."""
    prefix = "baselines/predictor/" + ("" if split == "test" else f"{split}/")
    view = RunGroup(group.name, group.config, group.runs, {})
    for key, stat in group.stats.items():
        if key.startswith(prefix) and "/" not in key[len(prefix) :]:
            view.stats[f"{split}/{key[len(prefix) :]}"] = stat
    return horizon_keys(view, split)


def horizon_figure(
    groups: Sequence[RunGroup],
    split: str = "test",
    parts: Sequence[str] = ("median", "best"),
) -> Figure | None:
    """Error vs prediction horizon: one row of panels per run family, one column per
    (metric, part), e.g. ADE median | ADE best | FDE median | FDE best.

    Each run has its own (colour, line style) pair in every panel; a refiner family also shows
    its predictor alone (the runs' own ``baselines.predictor`` block: same windows, same seed)
    in black. Seeds' std is a shaded band. Each row's legend sits to the right of the row,
    outside the axes; columns share their y axis, so rows compare at a glance.

    Args:
        groups: run groups with ``<split>/<metric>_<h>s_<part>`` keys.
        split: ``test`` or ``val``.
        parts: which of ``best``, ``median``, ``worst`` get a column (per metric).

    Returns:
        The figure, or None if no group reports horizon keys.
    """
    data = {g.name: horizon_keys(g, split) for g in groups}
    drawn = [g for g in groups if data[g.name]]
    metrics = sorted(
        {m for g in drawn for m, _ in data[g.name]},
        key=lambda m: (METRICS.index(m) if m in METRICS else len(METRICS), m),
    )
    columns = [
        (metric, part)
        for metric in metrics
        for part in parts
        if any(part in v for g in drawn for (m, _), v in data[g.name].items() if m == metric)
    ]
    if not columns:
        log.info("no horizon keys in %s metrics; horizon plot skipped", split)
        return None
    families = by_family(drawn, lambda g: family_of(g.config))
    styles = run_styles(g.name for g in drawn)
    n_rows, n_cols = len(families), len(columns)
    fig = Figure(figsize=(2.9 * n_cols + 3.6, 2.5 * n_rows + 0.5), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False, sharey="col")
    horizons = sorted({s for g in drawn for _, s in data[g.name]})
    for r, (family, members) in enumerate(families):
        lines = [(g.name, data[g.name], styles[g.name], 1.5) for g in members]
        if family != family_of({"refiner": "none"}):
            for i, (name, base) in enumerate(_family_baselines(members, split).items()):
                ref = LineStyle("black", LINESTYLES[i % len(LINESTYLES)], "")
                lines.append((f"{name} alone (in-run baseline)", base, ref, 1.0))
        for c, (metric, part) in enumerate(columns):
            ax = axes[r, c]
            for label, h, style, lw in lines:
                _horizon_line(ax, h, metric, part, label, style, lw)
            ax.set_xticks(horizons)
            ax.set_xticklabels([f"{s:g}" for s in horizons])
            readable_ticks(ax)
            if r == 0:
                unit = unit_label(metric)
                ax.set_title(
                    f"{METRIC_LABELS.get(metric, metric)}, {PART_TITLES.get(part, part)} ({unit})",
                    fontsize=9,
                )
            if r == n_rows - 1:
                ax.set_xlabel("horizon (s)", fontsize=9)
            if c == 0:
                ax.set_ylabel(wrap(family, 26), fontsize=9)
        legend_outside(axes[r, -1])
    fig.suptitle(f"{split} error vs prediction horizon", fontsize=10)
    return fig


def _family_baselines(
    members: Sequence[RunGroup], split: str
) -> dict[str, dict[tuple[str, float], dict[str, Stat]]]:
    """Predictor name -> its in-run baseline horizon values (the first run group having them)."""
    out: dict[str, dict[tuple[str, float], dict[str, Stat]]] = {}
    for g in members:
        name = predictor_name(g.config)
        if name not in out:
            base = _baseline_horizon(g, split)
            if base:
                out[name] = base
    return out


def _horizon_line(
    ax: Axes,
    h: dict[tuple[str, float], dict[str, Stat]],
    metric: str,
    part: str,
    label: str,
    style: LineStyle,
    lw: float,
) -> None:
    """One run's ``part`` error of ``metric`` over the horizons (with a ±std band over seeds)."""
    pts = sorted((s, v[part]) for (m, s), v in h.items() if m == metric and part in v)
    if not pts:
        return
    x = [s for s, _ in pts]
    y = [st.mean for _, st in pts]
    ax.plot(x, y, **style.kwargs(), lw=lw, ms=3.5, label=label)
    if any(st.n > 1 for _, st in pts):
        lo = [st.mean - st.std for _, st in pts]
        hi = [st.mean + st.std for _, st in pts]
        ax.fill_between(x, lo, hi, color=style.color, alpha=0.15, lw=0)


def save_figure(fig: Figure, out_path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG (the folder is made); return the path."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=dpi)
    return out_path


def plot_horizon(
    groups: Sequence[RunGroup],
    out_path: str | Path,
    split: str = "test",
    parts: Sequence[str] = ("median", "best"),
) -> Path | None:
    """Write :func:`horizon_figure` to ``out_path``.

    Returns:
        ``out_path``, or None (nothing written) if no group reports horizon keys.
    """
    fig = horizon_figure(groups, split, parts)
    return None if fig is None else save_figure(fig, out_path)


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
    PREDICTOR_METRIC: "val ADE of the sample mean (whole-pose L2, m)",
    "val/loss": "val loss (predictor's training loss)",
}


def learning_curves_figure(entries: Sequence[CurveEntry]) -> Figure | None:
    """Every run's validation curve: one panel per (metric, run family), one line per run.

    x is optimiser steps taken, y the metric the run is judged on (val median whole-pose ADE in
    m for refiner runs, val loss or the sample mean's ADE for predictor runs). The grey span is
    the plateau window (the last quarter of training; one span per distinct run length); a star
    marks where a run at its plateau flattened (``plateau_step``), a cross the last point of a
    run still improving. Each run has its own (colour, line style) pair; each panel's legend
    sits to its right, outside the axes.

    Args:
        entries: the runs (:func:`prediflow.report.curves.learning_curves`).

    Returns:
        The figure, or None if no run has a curve.
    """
    drawn = [e for e in entries if e.curve is not None and e.curve.steps]
    if not drawn:
        log.info("no run has a validation curve in a CSV log; learning curves skipped")
        return None
    metrics = sorted({e.curve.metric for e in drawn}, key=lambda m: (m != REFINER_METRIC, m))
    panels = [
        (metric, family, mine)
        for metric in metrics
        for family, mine in by_family(
            [e for e in drawn if e.curve.metric == metric], lambda e: e.family
        )
    ]
    styles = run_styles(e.label for e in drawn)
    fig = Figure(figsize=(10.5, 2.9 * len(panels) + 0.6), layout="constrained")
    axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    for ax, (metric, family, mine) in zip(axes, panels, strict=True):
        windows = {tuple(e.verdict["window_steps"]) for e in mine if e.verdict.get("window_steps")}
        for start, end in windows:  # runs of one length share their window: shade it once
            ax.axvspan(start, end, color="0.5", alpha=0.12, lw=0)
        for entry in mine:
            _draw_curve(ax, entry, styles[entry.label])
        ax.set_xlabel("optimiser steps", fontsize=9)
        ax.set_ylabel(wrap(CURVE_LABELS.get(metric, metric), 24), fontsize=9)
        ax.set_title(family or metric, fontsize=9, loc="left")
        readable_ticks(ax)
        legend_outside(ax)
    fig.suptitle(
        "validation curves: grey = last quarter of training, star = plateau step, "
        "X = still improving at the end",
        fontsize=10,
    )
    return fig


def plot_learning_curves(entries: Sequence[CurveEntry], out_path: str | Path) -> Path | None:
    """Write :func:`learning_curves_figure` to ``out_path``.

    Returns:
        ``out_path``, or None (nothing written) if no run has a curve.
    """
    fig = learning_curves_figure(entries)
    return None if fig is None else save_figure(fig, out_path)


def _draw_curve(ax: Axes, entry: CurveEntry, style: LineStyle) -> None:
    """One run's line and its verdict marker."""
    curve, verdict = entry.curve, entry.verdict
    x, y = curve.steps, curve.values
    if verdict.get("plateau"):
        tag = f"plateau from step {verdict.get('plateau_step'):g}"
    elif verdict.get("reason"):
        tag = "undecided"
    else:
        tag = f"still improving ({100 * (verdict.get('rel_change') or 0.0):+.1f} %)"
    ax.plot(x, y, **style.kwargs(), lw=1.5, ms=3, label=f"{entry.label}: {tag}")
    at = verdict.get("plateau_step") if verdict.get("plateau") else None
    if at is not None and at in x:
        ax.plot([at], [y[x.index(at)]], "*", color=style.color, ms=12, mec="black", mew=0.6)
    elif not verdict.get("plateau"):
        ax.plot([x[-1]], [y[-1]], "X", color=style.color, ms=8, mec="black", mew=0.6)
