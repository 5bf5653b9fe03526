"""The report's figures are readable: one panel per family, outside legends, distinct styles.

Checked on the figure objects, never on pixels: the number of axes, that every legend's
bounding box lies outside every axes' box, that no two runs share a (colour, line style) pair,
and that median and best errors sit in separate panels.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.legend import Legend

from prediflow.report.curves import Curve, CurveEntry, curve_verdict
from prediflow.report.plots import horizon_figure, learning_curves_figure, plot_horizon
from prediflow.report.runs import RunGroup, Stat
from prediflow.report.style import family_of, run_styles
from prediflow.viz.figure import comparison_figure
from prediflow.viz.windows import WindowPrediction

# (row name, refiner): 2 predictors, 4 flow variants, 2 deterministic refiners.
RUNS = [
    ("TransFusion", "none"),
    ("SwiftDiff", "none"),
    ("SwiftDiff + PrediFlow", "flow"),
    ("SwiftDiff + Stoch. Refiner", "flow"),
    ("SwiftDiff + PrediFlow (agg=all)", "flow"),
    ("SwiftDiff + PrediFlow (n_steps=8)", "flow"),
    ("SwiftDiff + Det. Interaction-aware Refiner", "det"),
    ("SwiftDiff + Det. Refiner", "det"),
]
HORIZONS = (0.5, 1.0, 1.5, 2.0)


def _draw(fig: Figure) -> object:
    """Lay out and render ``fig`` with Agg; return the renderer (for window extents)."""
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _legends(fig: Figure) -> list[Legend]:
    found = list(fig.legends)
    found += [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return found


def _assert_legends_outside(fig: Figure, expected: int) -> None:
    renderer = _draw(fig)
    legends = _legends(fig)
    assert len(legends) == expected
    boxes = [ax.get_window_extent(renderer) for ax in fig.axes if ax.get_visible()]
    for legend in legends:
        box = legend.get_window_extent(renderer)
        assert box.width > 0 and box.height > 0
        for ax_box in boxes:
            assert not box.overlaps(ax_box), (legend, box, ax_box)


def _styles_by_label(fig: Figure) -> dict[str, set[tuple]]:
    """Label -> the (colour, line style) pairs of its lines in every panel."""
    out: dict[str, set[tuple]] = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            label = line.get_label()
            if label.startswith("_"):
                continue
            out.setdefault(label, set()).add((to_rgba(line.get_color()), line.get_linestyle()))
    return out


def _assert_distinct_styles(fig: Figure, n_runs: int) -> None:
    styles = _styles_by_label(fig)
    assert len(styles) >= n_runs
    assert all(len(pairs) == 1 for pairs in styles.values()), styles  # one style per run
    pairs = [next(iter(p)) for p in styles.values()]
    assert len(set(pairs)) == len(pairs)  # and no two runs share one


def _groups() -> list[RunGroup]:
    groups = []
    for i, (name, refiner) in enumerate(RUNS):
        stats = {}
        for h in HORIZONS:
            for metric, scale in (("ade", 0.5), ("fde", 1.0)):
                stats[f"test/{metric}_{h:g}s_median"] = Stat(scale * (0.1 + 0.1 * h + 0.01 * i))
                stats[f"test/{metric}_{h:g}s_best"] = Stat(scale * (0.05 + 0.05 * h + 0.01 * i))
                if refiner != "none":  # the refiner run's own predictor-alone numbers
                    base = f"baselines/predictor/{metric}_{h:g}s_median"
                    stats[base] = Stat(scale * (0.1 + 0.12 * h))
        config = {"refiner": refiner, "predictor": "swiftdiff" if "Swift" in name else "x"}
        groups.append(RunGroup(name, config, [], stats))
    return groups


def test_styles_are_distinct_for_many_runs() -> None:
    styles = run_styles(f"run {i}" for i in range(40))
    pairs = {(s.color, s.linestyle) for s in styles.values()}
    assert len(pairs) == 40
    assert run_styles(["a", "b", "a"]).keys() == {"a", "b"}


def test_horizon_figure_has_a_panel_row_per_family_and_a_column_per_metric_part() -> None:
    fig = horizon_figure(_groups())
    families = {family_of({"refiner": r}) for _, r in RUNS}
    assert len(families) == 3
    assert len(fig.axes) == 3 * 4  # rows: families; columns: ADE med, ADE best, FDE med, best
    top = [ax.get_title() for ax in fig.axes[:4]]
    assert ["median" in t for t in top] == [True, False, True, False]
    assert ["best" in t for t in top] == [False, True, False, True]
    assert [t.startswith("ADE") for t in top] == [True, True, False, False]
    # each panel holds its family's runs only (+ the in-run predictor baseline for refiners)
    first_row = {line.get_label() for line in fig.axes[0].get_lines()}
    assert first_row == {"TransFusion", "SwiftDiff"}
    flow_row = {line.get_label() for line in fig.axes[4].get_lines()}
    assert len(flow_row) == 5 and "SwiftDiff alone (in-run baseline)" in flow_row
    _assert_legends_outside(fig, expected=3)  # one legend per row, right of the row
    _assert_distinct_styles(fig, len(RUNS))
    for ax in fig.axes:
        labels = [t for t in ax.get_xticklabels() if t.get_text()]
        assert [t.get_text() for t in labels] == ["0.5", "1", "1.5", "2"]
        assert min(t.get_fontsize() for t in labels) >= 8


def test_horizon_figure_median_only_and_png(tmp_path: Path) -> None:
    fig = horizon_figure(_groups()[:2], parts=("median",))
    assert len(fig.axes) == 2  # one family, ADE and FDE medians
    out = plot_horizon(_groups()[:2], tmp_path / "h.png", parts=("median",))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_learning_curves_one_panel_per_metric_and_family() -> None:
    steps = list(range(10, 410, 20))
    entries = []
    for i, (name, refiner) in enumerate(RUNS):
        metric = "val/ade_mean" if refiner == "none" else "val/ade_median"
        values = [0.2 + 0.1 * math.exp(-s / (50 + 20 * i)) for s in steps]
        curve = Curve(metric, steps, values)
        family = family_of({"refiner": refiner})
        entries.append(
            CurveEntry(f"{name}, seed 0", Path("."), curve, curve_verdict(curve, metric), family)
        )
    entries.append(CurveEntry("no curve", Path("."), None, curve_verdict(None, "val/ade_median")))
    fig = learning_curves_figure(entries)
    assert len(fig.axes) == 3  # (ade_median: flow, det), (ade_mean: predictors)
    assert [ax.get_title(loc="left") for ax in fig.axes] == [
        family_of({"refiner": "flow"}),
        family_of({"refiner": "det"}),
        family_of({"refiner": "none"}),
    ]
    _assert_legends_outside(fig, expected=3)
    _assert_distinct_styles(fig, len(RUNS))
    assert learning_curves_figure(entries[-1:]) is None


def _window(index: int, noise: float, rng: np.random.Generator) -> WindowPrediction:
    base = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.2, 0, 1.3], [-0.2, 0, 1.3]])
    t = np.arange(9, dtype=float)[:, None, None] / 6
    human = base + np.array([0.5, 0.0, 0.0]) * t  # (9, 4, 3)
    robot = np.broadcast_to(np.array([[0.8, 0, 0], [0.8, 0, 0.5], [0.5, 0, 0.7]]), (9, 3, 3))
    samples = human[3:][None] + rng.normal(0, noise, (4, 6, 4, 3))
    return WindowPrediction(index, "handover_r2h", human[:3], human[3:], samples, robot.copy())


def test_fig5_comparison_figure() -> None:
    n_frames = 3
    rng = np.random.default_rng(0)
    rows = [
        ("test window 3 · SwiftDiff alone", _window(3, 0.1, rng)),
        ("test window 3 · SwiftDiff + PrediFlow", _window(3, 0.02, rng)),
        ("test window 8 · SwiftDiff alone", _window(8, 0.1, rng)),
    ]
    fig = comparison_figure(
        rows, [-1, 0, 1, 1], [(0, 1), (1, 2)], fps=6.0, n_frames=n_frames, n_shown=2
    )
    assert len(fig.axes) == len(rows) * n_frames
    assert all(ax.name == "3d" for ax in fig.axes)
    _assert_legends_outside(fig, expected=1)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["observed human", "ground truth", "sample 1", "sample 2", "robot"]
    # the rows of one window share their limits, so the models compare at a glance
    assert fig.axes[0].get_xlim() == fig.axes[n_frames].get_xlim()
    # each row is titled with its model and its errors
    titles = [sf._suptitle.get_text() for sf in fig.subfigs]
    assert titles[1].startswith("test window 3 · SwiftDiff + PrediFlow: ADE best")
