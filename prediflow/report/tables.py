"""The paper's tables from run groups, rendered as Markdown, LaTeX (booktabs) or CSV.

Tables (see ``docs/report.md``):

Units. ADE, FDE, MMADE, MMFDE, their horizon errors and APD are the paper's **whole-pose L2**
norm: per frame, the norm of the flattened 3J pose difference, in metres. That is not a
per-joint error: with J joints it is up to √J times the mean per-joint error (34 joints: 5.8x).
Headers say "whole-pose L2, m". Runs that report the per-joint mean error (``mpjpe_*`` keys,
:mod:`prediflow.metrics.displacement`) get an "MPJPE-B/M/W (m)" column next to ADE in
Tables I-III; older ``metrics.json`` files without it render as before, with no MPJPE column
(or "–" cells when other runs of the report have one).

- ``improvement`` (Table I): the predictor, the chosen refiner (flow + robot + mean by default)
  and the percentage of improvement ``(pred - ref) / pred * 100`` per metric and B/M/W.
- ``comparison`` (Table II): every predictor and refiner with its inference time, plus the
  predictor-only baselines "sample mean" and "shrunk toward mean", the constant pose and the
  kNN reference (its K samples and their mean, never bold) when runs report them.
- ``aggregation`` (Table III): mean vs all residual aggregation for the flow refiner.
- ``events``: median ADE / FDE per event type (``<split>/group/<event>/<metric>`` keys).
- ``horizon``: B/M/W error at each horizon (``<split>/<metric>_<h>s_<best|median|worst>`` keys).
- ``calibration``: energy score, coverage of the truth by the samples' central 50 % ball (overall
  and per horizon) and the rank histogram's distance from flat, for every run and for its
  predictor alone (``<split>/energy_score``, ``coverage*``, ``rank_hist_<j>`` keys;
  :mod:`prediflow.metrics.calibration`).

``tables.md`` ends with a "Pictures" section linking the PNG strips and GIFs that
``python -m prediflow.viz`` left in each run's ``viz/`` folder (:func:`pictures_markdown`).

A table whose runs are missing becomes an :class:`Omitted` entry (one line in the output), never
an exception. Numbers of several seeds print as ``mean ± std``.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

from prediflow.report.runs import RunGroup, Stat, predictor_name

# The whole-pose metrics every run reports; the per-joint one joins them when a run has it.
METRICS = ("ade", "fde", "mmade", "mmfde")
PER_JOINT = "mpjpe"
PARTS = ("best", "median", "worst")
METRIC_LABELS = {
    "ade": "ADE",
    "fde": "FDE",
    "mmade": "MMADE",
    "mmfde": "MMFDE",
    PER_JOINT: "MPJPE",
}
WHOLE_POSE = "whole-pose L2, m"
UNITS_NOTE = (
    "Whole-pose L2 (ADE, FDE, MMADE, MMFDE, APD): per frame, the L2 norm of the flattened "
    "pose difference over all J joints x 3 coordinates, in metres; not a per-joint error (up "
    "to sqrt(J) times the mean per-joint error)."
)
MPJPE_NOTE = (
    " MPJPE: mean over joints and frames of each joint's 3-D Euclidean error, in metres; like "
    "ADE, B/M/W is the min / lower median / max over samples, each metric choosing its own "
    "sample."
)
PREDICTOR_ORDER = ("dlow", "humanmac", "transfusion", "swiftdiff")
# Row order of Table II: predictors, honest baselines, refiners, and PrediFlow last (as the paper).
REFINER_ORDER = (
    ("flow", False),
    ("det", True),
    ("det", False),
    ("gcn", False),
    ("gcn", True),
    ("flow", True),
)
AGG_LABELS = {
    "all": "Adding individual residuals (full stochasticity)",
    "mean": "Adding mean of residuals (robustness)",
}
# A horizon key: "<metric>_<seconds>s_<part>", e.g. "fde_0.5s_best".
HORIZON_RE = re.compile(r"^(?P<metric>.+?)_(?P<h>\d+(\.\d+)?)s_(?P<part>best|median|worst)$")
EVENT_METRICS = ("ade_median", "ade_worst", "fde_median")

Getter = Callable[[str], "Stat | None"]


@dataclass(frozen=True)
class Column:
    """A table column: a header and the parts of each cell (B/M/W, or one value)."""

    header: str
    parts: tuple[str, ...] = ("value",)
    fmt: str = ".3f"
    bold_min: bool = True  # bold the lowest value per part (off where lower is not better)


@dataclass
class Cell:
    """One cell: numbers (one per column part) or a text, with per-part bold flags."""

    values: tuple[Stat | None, ...] = ()
    text: str | None = None
    percent: bool = False
    bold: tuple[bool, ...] = ()


@dataclass
class Row:
    """A table row; ``section`` draws a rule above it (LaTeX ``\\midrule``)."""

    label: str
    cells: list[Cell]
    section: bool = False
    compare: bool = True  # take part in "best per column" bolding
    n_seeds: int = 1  # shown after the label in Markdown / LaTeX when > 1


@dataclass
class Table:
    """A rendered-format-independent table."""

    key: str
    title: str
    columns: list[Column]
    rows: list[Row] = field(default_factory=list)
    note: str = ""

    def bold_best(self) -> None:
        """Bold the lowest mean of every numeric column part among rows with ``compare``."""
        for c, col in enumerate(self.columns):
            if not col.bold_min:
                continue
            for p in range(len(col.parts)):
                vals = [
                    (r.cells[c].values[p].mean, r)
                    for r in self.rows
                    if r.compare
                    and len(r.cells[c].values) > p
                    and r.cells[c].values[p] is not None
                ]
                if len(vals) < 2:
                    continue
                best = min(v for v, _ in vals)
                for v, r in vals:
                    cell = r.cells[c]
                    flags = list(cell.bold) or [False] * len(cell.values)
                    flags[p] = flags[p] or v == best
                    cell.bold = tuple(flags)


@dataclass(frozen=True)
class Omitted:
    """A table that could not be built, with the one-line reason."""

    key: str
    title: str
    reason: str


Item = Table | Omitted


# ---------------------------------------------------------------------------- helpers


def _getter(group: RunGroup, prefix: str) -> Getter:
    return lambda key: group.get(prefix + key)


def unit_label(metric: str) -> str:
    """The unit of a metric's header: ``"m"`` for MPJPE, ``"whole-pose L2, m"`` otherwise."""
    return "m" if metric == PER_JOINT else WHOLE_POSE


def bmw_metrics(groups: Sequence[RunGroup]) -> tuple[str, ...]:
    """The B/M/W metrics of the tables: ``METRICS``, with MPJPE after ADE when any run has it."""
    has = any(k.rsplit("/", 1)[-1].startswith(f"{PER_JOINT}_") for g in groups for k in g.stats)
    return ("ade", PER_JOINT, *METRICS[1:]) if has else METRICS


def _units_note(metrics: Sequence[str]) -> str:
    return UNITS_NOTE + (MPJPE_NOTE if PER_JOINT in metrics else "")


def _join_notes(*notes: str) -> str:
    return " ".join(n for n in notes if n)


def _bmw_columns(metrics: Sequence[str] = METRICS) -> list[Column]:
    return [Column(f"{METRIC_LABELS[m]}-B/M/W ({unit_label(m)})", PARTS) for m in metrics]


def _bmw_cells(get: Getter, metrics: Sequence[str] = METRICS) -> list[Cell]:
    return [Cell(tuple(get(f"{m}_{p}") for p in PARTS)) for m in metrics]


def _has_bmw(get: Getter) -> bool:
    return any(get(f"{m}_{p}") is not None for m in METRICS for p in PARTS)


def _group_row(group: RunGroup, cells: list[Cell], **kw: bool) -> Row:
    return Row(group.name, cells, n_seeds=len(group.runs), **kw)


def _cfg(group: RunGroup, key: str, default: object = None) -> object:
    return group.config.get(key, default)


def _refiner(group: RunGroup) -> str:
    return str(_cfg(group, "refiner") or "none").lower()


def _matches(group: RunGroup, refiner: str, robot_cond: bool, agg: str) -> bool:
    return (
        _refiner(group) == refiner
        and bool(_cfg(group, "robot_cond", False)) == robot_cond
        and str(_cfg(group, "agg", "mean")) == agg
    )


def _predictor_source(
    group: RunGroup, groups: Sequence[RunGroup], split: str
) -> tuple[Getter, RunGroup] | None:
    """Raw-predictor numbers for ``group``: its ``baselines.predictor`` block, else a none run."""
    # The baselines block is computed on the test windows only.
    if split == "test" and group.has_prefix("baselines/predictor/"):
        return _getter(group, "baselines/predictor/"), group
    pred = _cfg(group, "predictor")
    for g in groups:
        if (
            _refiner(g) == "none"
            and _cfg(g, "predictor") == pred
            and _has_bmw(_getter(g, f"{split}/"))
        ):
            return _getter(g, f"{split}/"), g
    return None


def _inference_time(group: RunGroup) -> Stat | None:
    total = group.get("timing/total_s")
    if total is not None:
        return total
    parts = [group.get("timing/predictor_s"), group.get("timing/refiner_s")]
    parts = [p for p in parts if p is not None]
    return Stat(sum(p.mean for p in parts), 0.0, 1) if parts else None


def _pred_rank(group: RunGroup) -> int:
    p = str(_cfg(group, "predictor", ""))
    return PREDICTOR_ORDER.index(p) if p in PREDICTOR_ORDER else len(PREDICTOR_ORDER)


def _ref_rank(group: RunGroup) -> int:
    key = (_refiner(group), bool(_cfg(group, "robot_cond", False)))
    return REFINER_ORDER.index(key) if key in REFINER_ORDER else len(REFINER_ORDER)


# ---------------------------------------------------------------------------- tables


def table_improvement(
    groups: Sequence[RunGroup],
    split: str = "test",
    refiner: str = "flow",
    robot_cond: bool = True,
    agg: str = "mean",
) -> Item:
    """Table I: the predictor, the chosen refiner, and the percentage of improvement.

    Improvement per metric and part is ``(pred - ref) / pred * 100`` on the seed means (positive
    = the refiner lowers the error; bold in the output).

    Args:
        groups: run groups.
        split: ``test`` or ``val``.
        refiner: config ``refiner`` of the chosen row.
        robot_cond: config ``robot_cond`` of the chosen row.
        agg: config ``agg`` of the chosen row.

    Returns:
        The table, or :class:`Omitted` if the refiner run or its predictor numbers are missing.
    """
    title = "Table I: percentage of improvement with the refiner"
    chosen = [g for g in groups if _matches(g, refiner, robot_cond, agg)]
    if not chosen:
        return Omitted(
            "improvement",
            title,
            f"no run with refiner={refiner} robot_cond={robot_cond} agg={agg}",
        )
    metrics = bmw_metrics(groups)
    table = Table(
        "improvement",
        title,
        _bmw_columns(metrics),
        note=_join_notes(
            "Improvement = (predictor - refiner) / predictor x 100; bold = improved.",
            _units_note(metrics),
        ),
    )
    for g in chosen:
        source = _predictor_source(g, groups, split)
        if source is None:
            continue
        pred_get, _ = source
        ref_get = _getter(g, f"{split}/")
        table.rows.append(
            Row(predictor_name(g.config), _bmw_cells(pred_get, metrics), section=bool(table.rows))
        )
        table.rows.append(_group_row(g, _bmw_cells(ref_get, metrics)))
        cells = []
        for m in metrics:
            vals, bold = [], []
            for p in PARTS:
                pv, rv = pred_get(f"{m}_{p}"), ref_get(f"{m}_{p}")
                if pv is None or rv is None or pv.mean == 0:
                    vals.append(None)
                    bold.append(False)
                    continue
                pct = (pv.mean - rv.mean) / pv.mean * 100.0
                vals.append(Stat(pct))
                bold.append(pct > 0)
            cells.append(Cell(tuple(vals), percent=True, bold=tuple(bold)))
        table.rows.append(Row("Percentage of improvement", cells, section=True))
    if not table.rows:
        return Omitted(
            "improvement",
            title,
            "no predictor numbers (no baselines.predictor block and no refiner=none run)",
        )
    return table


def table_comparison(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """Table II: predictors, honest baselines and refiners, with inference time.

    Args:
        groups: run groups.
        split: ``test`` or ``val``.

    Returns:
        The table (bold = lowest per column part), or :class:`Omitted` if there are no runs.
    """
    title = "Table II: comparison with other predictors and refiners"
    metrics = bmw_metrics(groups)
    cols = [Column("Inference Time (s)", fmt=".4g"), *_bmw_columns(metrics)]
    with_metrics = [g for g in groups if _has_bmw(_getter(g, f"{split}/"))]
    if not with_metrics:
        return Omitted("comparison", title, f"no run reports {split} metrics")
    table = Table("comparison", title, cols)
    preds = sorted((g for g in with_metrics if _refiner(g) == "none"), key=_pred_rank)
    refs = sorted(
        (g for g in with_metrics if _refiner(g) != "none"),
        key=lambda g: (_ref_rank(g), _pred_rank(g), str(_cfg(g, "agg", "mean")) != "mean", g.name),
    )
    for g in preds:
        table.rows.append(
            _group_row(
                g,
                [Cell((_inference_time(g),)), *_bmw_cells(_getter(g, f"{split}/"), metrics)],
            )
        )
    # Predictors without their own run, and the predictor-only baselines, from baselines blocks.
    seen = {_cfg(g, "predictor") for g in preds}
    base_rows: list[Row] = []
    knn_rows: list[Row] = []
    if split == "test":
        for g in refs:
            pred = _cfg(g, "predictor")
            if pred in seen or not g.has_prefix("baselines/predictor/"):
                continue
            seen.add(pred)
            table.rows.append(
                Row(
                    predictor_name(g.config),
                    [
                        Cell((g.get("timing/predictor_s"),)),
                        *_bmw_cells(_getter(g, "baselines/predictor/"), metrics),
                    ],
                )
            )
        # The constant-pose baseline does not depend on the predictor: one row.
        for g in [*refs, *preds]:
            get = _getter(g, "baselines/last_frame/")
            if _has_bmw(get):
                base_rows.append(
                    Row(
                        "Constant pose (last observed frame held)",
                        [Cell((None,)), *_bmw_cells(get, metrics)],
                    )
                )
                break
        knn_rows = _knn_rows([*refs, *preds], metrics)
        base_rows.extend(knn_rows)
        done: set[object] = set()
        for g in [*refs, *preds]:
            pred = _cfg(g, "predictor")
            if pred in done:
                continue
            name = predictor_name(g.config)
            for block, label in (("sample_mean", "sample mean"), ("shrink", "shrunk toward mean")):
                get = _getter(g, f"baselines/{block}/")
                if not _has_bmw(get):
                    continue
                done.add(pred)
                factor = get("shrink_factor")
                if factor is not None:
                    if factor.mean in (0.0, 1.0):
                        continue  # the sample mean's row (0) or the predictor's own row (1)
                    label += f" (factor {factor.mean:.2f})"
                base_rows.append(
                    Row(f"{name} {label}", [Cell((None,)), *_bmw_cells(get, metrics)])
                )
    for i, r in enumerate(base_rows):
        r.section = i == 0 and bool(table.rows)
    table.rows.extend(base_rows)
    for i, g in enumerate(refs):
        table.rows.append(
            _group_row(
                g,
                [Cell((_inference_time(g),)), *_bmw_cells(_getter(g, f"{split}/"), metrics)],
                section=i == 0 and bool(table.rows),
            )
        )
    table.bold_best()
    notes = []
    if len(base_rows) > len(knn_rows):
        notes.append(
            "Baseline rows use the predictor's samples only; their inference time "
            "is about the predictor's."
        )
    if knn_rows:
        notes.append(
            "kNN reference: the futures of the K training windows with the closest observed "
            "human motion (standardised features) as K samples, and their mean; a reference of "
            "what the data allow, not a competitor (never bold)."
        )
    notes.append(_units_note(metrics))
    table.note = " ".join(notes)
    return table


def _knn_rows(groups: Sequence[RunGroup], metrics: Sequence[str] = METRICS) -> list[Row]:
    """The kNN reference rows (its K samples, then their mean), once per distinct K.

    The reference depends on the data and K only, not on the predictor: the first run reporting
    ``baselines/knn/`` for a K gives its rows. Runs written before the reference have none.
    """
    rows: list[Row] = []
    seen: set[object] = set()
    for g in groups:
        get = _getter(g, "baselines/knn/")
        if not _has_bmw(get):
            continue
        k = get("k")
        key = None if k is None else k.mean
        if key in seen:
            continue
        seen.add(key)
        tag = "" if k is None else f"K={k.mean:g} "
        rows.append(
            Row(
                f"kNN reference ({tag}nearest training futures)",
                [Cell((None,)), *_bmw_cells(get, metrics)],
                compare=False,
            )
        )
        mean_get = _getter(g, "baselines/knn_mean/")
        if _has_bmw(mean_get):
            rows.append(
                Row(
                    f"kNN reference mean (of the {tag}futures)",
                    [Cell((None,)), *_bmw_cells(mean_get, metrics)],
                    compare=False,
                )
            )
    return rows


def table_aggregation(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """Table III: mean vs all residual aggregation of the flow refiner.

    Args:
        groups: run groups.
        split: ``test`` or ``val``.

    Returns:
        The table, or :class:`Omitted` unless a flow config exists with both ``agg`` values.
    """
    title = "Table III: residual aggregation strategies"
    flows = [g for g in groups if _refiner(g) == "flow"]

    def rest(g: RunGroup) -> dict:
        return {k: v for k, v in g.config.items() if k != "agg"}

    pairs = []
    for g_all in flows:
        if str(_cfg(g_all, "agg")) != "all":
            continue
        for g_mean in flows:
            if str(_cfg(g_mean, "agg", "mean")) == "mean" and rest(g_mean) == rest(g_all):
                pairs.append((g_all, g_mean))
    if not pairs:
        return Omitted(
            "aggregation", title, "needs flow-refiner runs with both agg=mean and agg=all"
        )
    has_apd = any(g.get(f"{split}/apd") is not None for pair in pairs for g in pair)
    metrics = bmw_metrics(groups)
    cols = [Column("Aggregation", ("text",), bold_min=False), *_bmw_columns(metrics)]
    if has_apd:
        # Higher APD means more diverse, not better: never bolded.
        cols.append(Column(f"APD ({WHOLE_POSE})", bold_min=False))
    table = Table("aggregation", title, cols, note=_units_note(metrics))
    for g_all, g_mean in pairs:
        first = len(table.rows)
        source = _predictor_source(g_mean, groups, split)
        if source is not None:
            get = source[0]
            cells = [Cell(text="N/A"), *_bmw_cells(get, metrics)]
            if has_apd:
                cells.append(Cell((get("apd"),)))
            table.rows.append(
                Row(predictor_name(g_mean.config), cells, section=bool(first), compare=False)
            )
        for i, g in enumerate((g_all, g_mean)):
            get = _getter(g, f"{split}/")
            cells = [
                Cell(text=AGG_LABELS[str(_cfg(g, "agg", "mean"))]),
                *_bmw_cells(get, metrics),
            ]
            if has_apd:
                cells.append(Cell((get("apd"),)))
            table.rows.append(_group_row(g, cells, section=i == 0 and len(table.rows) > 0))
    table.bold_best()
    return table


def table_events(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """Median ADE / FDE per event type, one column per event.

    Args:
        groups: run groups.
        split: ``test`` or ``val``.

    Returns:
        The table, or :class:`Omitted` if no run reports ``<split>/group/...`` keys.
    """
    title = "Per-event-type error (ADE-M / ADE-W / FDE-M)"
    prefix = f"{split}/group/"
    events: dict[str, None] = {}
    for g in groups:
        for k in g.stats:
            if k.startswith(prefix) and k.count("/") == 3:
                events[k.split("/")[2]] = None
    if not events:
        return Omitted("events", title, f"no run reports {prefix}<event>/<metric> keys")
    names = sorted(events)
    cols = [Column(f"{e} ADE-M / ADE-W / FDE-M ({WHOLE_POSE})", EVENT_METRICS) for e in names]
    table = Table("events", title, cols, note=UNITS_NOTE)
    for g in groups:
        if not g.has_prefix(prefix):
            continue
        table.rows.append(
            _group_row(
                g, [Cell(tuple(g.get(f"{prefix}{e}/{m}") for m in EVENT_METRICS)) for e in names]
            )
        )
    table.bold_best()
    return table


EXTRA_METRICS = (
    ("apd", f"APD ({WHOLE_POSE})", False),
    ("penetration_rate", "Penetration rate", True),
    ("residual_spread", "Residual spread", False),
)


def table_extras(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """Diversity (APD), human-robot penetration rate and the refiner's residual spread."""
    title = "Diversity, penetration and residual spread"
    present = [m for m in EXTRA_METRICS if any(g.get(f"{split}/{m[0]}") for g in groups)]
    if not present:
        return Omitted("extras", title, f"no run reports {split}/apd")
    table = Table("extras", title, [Column(h, bold_min=b) for _, h, b in present])
    for g in groups:
        if g.get(f"{split}/apd") is None:
            continue
        table.rows.append(_group_row(g, [Cell((g.get(f"{split}/{k}"),)) for k, _, _ in present]))
    table.bold_best()
    table.note = (
        "APD: mean whole-pose L2 distance between pairs of samples (m; higher = more diverse, "
        "not better). Penetration: share of predicted frames with a joint within "
        "eval.penetration_radius of a robot link. Residual spread: std over the M residuals "
        "relative to their mean's norm."
    )
    return table


def horizon_keys(group: RunGroup, split: str = "test") -> dict[tuple[str, float], dict[str, Stat]]:
    """The group's horizon values: ``(metric, seconds) -> {part: Stat}``."""
    out: dict[tuple[str, float], dict[str, Stat]] = {}
    prefix = f"{split}/"
    for key, stat in group.stats.items():
        if not key.startswith(prefix) or "/" in key[len(prefix) :]:
            continue
        m = HORIZON_RE.match(key[len(prefix) :])
        if m:
            out.setdefault((m["metric"], float(m["h"])), {})[m["part"]] = stat
    return out


def _metric_rank(metric: str) -> tuple[int, str]:
    return (METRICS.index(metric) if metric in METRICS else len(METRICS), metric)


def table_horizon(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """B/M/W error at each prediction horizon, one column per metric and horizon.

    Args:
        groups: run groups.
        split: ``test`` or ``val``.

    Returns:
        The table, or :class:`Omitted` if no run reports horizon keys.
    """
    title = "Error vs prediction horizon (B / M / W)"
    per_group = {g.name: horizon_keys(g, split) for g in groups}
    cols_keys = sorted(
        {k for h in per_group.values() for k in h}, key=lambda k: (_metric_rank(k[0]), k[1])
    )
    if not cols_keys:
        return Omitted("horizon", title, f"no run reports {split}/<metric>_<h>s_<part> keys")
    cols = [
        Column(f"{METRIC_LABELS.get(m, m)}@{h:g}s B/M/W ({unit_label(m)})", PARTS)
        for m, h in cols_keys
    ]
    table = Table("horizon", title, cols, note=UNITS_NOTE)
    for g in groups:
        h = per_group[g.name]
        if h:
            table.rows.append(
                _group_row(g, [Cell(tuple(h.get(k, {}).get(p) for p in PARTS)) for k in cols_keys])
            )
    table.bold_best()
    return table


COVERAGE_RE = re.compile(r"^coverage_(?P<h>\d+(\.\d+)?)s$")


def rank_hist_values(get: Getter) -> list[float] | None:
    """The rank-histogram shares ``rank_hist_0, rank_hist_1, ...`` of a getter (seed means)."""
    values = []
    while (stat := get(f"rank_hist_{len(values)}")) is not None:
        values.append(stat.mean)
    return values or None


def rank_tv(values: Sequence[float]) -> float:
    """Total-variation distance of a rank histogram from flat: ``1/2 sum_j |p_j - 1/n|``."""
    total = sum(values)
    return 0.5 * sum(abs(v / total - 1.0 / len(values)) for v in values) if total > 0 else 0.0


def table_calibration(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """Energy score, coverage (overall and per horizon) and rank-histogram flatness.

    One row per predictor alone (its ``baselines.predictor`` block or a ``refiner=none`` run),
    then one per run. Only the energy score is bolded (lowest); coverage is best at 0.5 and the
    histogram's distance from flat at 0.

    Args:
        groups: run groups.
        split: ``test`` or ``val``.

    Returns:
        The table, or :class:`Omitted` if no run reports ``<split>/energy_score``.
    """
    title = "Calibration: energy score, coverage of the truth, rank histogram"
    runs = [g for g in groups if g.get(f"{split}/energy_score") is not None]
    if not runs:
        return Omitted("calibration", title, f"no run reports {split}/energy_score")
    horizons = sorted(
        {
            float(m["h"])
            for g in runs
            for k in g.stats
            if k.startswith(f"{split}/") and (m := COVERAGE_RE.match(k[len(split) + 1 :]))
        }
    )
    cols = [
        Column("Energy score (m)"),
        Column("Coverage@50%", fmt=".2f", bold_min=False),
        *(Column(f"Cov.@{h:g}s", fmt=".2f", bold_min=False) for h in horizons),
        Column("Rank hist. TV from flat", fmt=".2f", bold_min=False),
    ]

    def cells(get: Getter) -> list[Cell]:
        hist = rank_hist_values(get)
        return [
            Cell((get("energy_score"),)),
            Cell((get("coverage"),)),
            *(Cell((get(f"coverage_{h:g}s"),)) for h in horizons),
            Cell((None if hist is None else Stat(rank_tv(hist)),)),
        ]

    table = Table("calibration", title, cols)
    # A predictor with its own refiner=none run gets that run's row, not a second one.
    seen: set[object] = {_cfg(g, "predictor") for g in runs if _refiner(g) == "none"}
    for g in sorted(runs, key=_pred_rank):
        source = _predictor_source(g, groups, split) if _refiner(g) != "none" else None
        pred = _cfg(g, "predictor")
        if source is None or pred in seen or source[0]("energy_score") is None:
            continue
        seen.add(pred)
        table.rows.append(Row(f"{predictor_name(g.config)} (predictor alone)", cells(source[0])))
    refs = sorted(runs, key=lambda g: (_refiner(g) != "none", _ref_rank(g), _pred_rank(g), g.name))
    for i, g in enumerate(refs):
        row = _group_row(g, cells(_getter(g, f"{split}/")), section=i == 0 and bool(table.rows))
        table.rows.append(row)
    table.bold_best()
    table.note = (
        "Energy score: E||X - y|| - E||X - X'||/2 over whole flattened futures (fair form; "
        "lower is better). Coverage: share of truths inside the central ball holding half the "
        "samples, by distance to the centre of samples and truth at each horizon (0.5 = "
        "calibrated, lower = too narrow or biased, higher = too wide). TV: total-variation "
        "distance of the truth's rank histogram from flat (0 = calibrated)."
    )
    return table


def build_tables(
    groups: Sequence[RunGroup],
    split: str = "test",
    refiner: str = "flow",
    robot_cond: bool = True,
    agg: str = "mean",
) -> list[Item]:
    """All tables, in the paper's order, then the event and horizon tables.

    Args:
        groups: run groups (:func:`prediflow.report.runs.group_runs`).
        split: ``test`` or ``val``.
        refiner: Table I's refiner.
        robot_cond: Table I's robot conditioning.
        agg: Table I's aggregation.

    Returns:
        One :class:`Table` or :class:`Omitted` per table.
    """
    return [
        table_improvement(groups, split, refiner, robot_cond, agg),
        table_comparison(groups, split),
        table_aggregation(groups, split),
        table_events(groups, split),
        table_extras(groups, split),
        table_horizon(groups, split),
        table_calibration(groups, split),
    ]


# ---------------------------------------------------------------------------- renderers


def _fmt(stat: Stat | None, fmt: str, percent: bool, bold: bool, tex: bool) -> str:
    if stat is None:
        return "--" if tex else "–"
    text = format(stat.mean, fmt)
    if percent:
        text += r"\%" if tex else "%"
    if stat.n > 1:
        text += (r"$\pm$" if tex else " ± ") + format(stat.std, fmt)
    if bold:
        text = rf"\textbf{{{text}}}" if tex else f"**{text}**"
    return text


def _cell_text(cell: Cell, col: Column, tex: bool) -> str:
    if cell.text is not None:
        return _tex_escape(cell.text) if tex else cell.text
    bold = cell.bold or (False,) * len(cell.values)
    return " / ".join(
        _fmt(v, col.fmt, cell.percent, b, tex) for v, b in zip(cell.values, bold, strict=True)
    )


def _label(row: Row) -> str:
    return f"{row.label} ({row.n_seeds} seeds)" if row.n_seeds > 1 else row.label


def _tex_escape(text: str) -> str:
    for a, b in (
        ("\\", r"\textbackslash{}"),
        ("&", r"\&"),
        ("%", r"\%"),
        ("_", r"\_"),
        ("#", r"\#"),
        ("$", r"\$"),
        ("{", r"\{"),
        ("}", r"\}"),
        ("±", r"$\pm$"),
    ):
        text = text.replace(a, b)
    return text


def to_markdown(items: Sequence[Item]) -> str:
    """Render tables as GitHub Markdown (pipe tables; omitted tables as one italic line)."""
    out = []
    for item in items:
        if isinstance(item, Omitted):
            out.append(f"_{item.title}: omitted ({item.reason})._\n")
            continue
        lines = [f"### {item.title}", ""]
        lines.append("| Model | " + " | ".join(c.header for c in item.columns) + " |")
        lines.append("|---|" + "---|" * len(item.columns))
        for r in item.rows:
            cells = [
                _cell_text(c, col, tex=False) for c, col in zip(r.cells, item.columns, strict=True)
            ]
            lines.append(f"| {_label(r)} | " + " | ".join(cells) + " |")
        if item.note:
            lines += ["", item.note]
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def to_latex(items: Sequence[Item]) -> str:
    """Render tables as booktabs LaTeX ``table*`` floats with ``B / M / W`` cells."""
    out = []
    for item in items:
        if isinstance(item, Omitted):
            out.append(f"% {_tex_escape(item.title)}: omitted ({_tex_escape(item.reason)}).\n")
            continue
        n = len(item.columns) + 1
        lines = [
            r"\begin{table*}[htbp]",
            rf"\caption{{{_tex_escape(item.title)}}}",
            r"\centering",
            rf"\begin{{tabular}}{{{'c' * n}}}",
            r"\toprule",
            "Model & " + " & ".join(_tex_escape(c.header) for c in item.columns) + r" \\ \midrule",
        ]
        for i, r in enumerate(item.rows):
            if r.section and i > 0:
                lines.append(r"\midrule")
            cells = [
                _cell_text(c, col, tex=True) for c, col in zip(r.cells, item.columns, strict=True)
            ]
            lines.append(f"{_tex_escape(_label(r))} & " + " & ".join(cells) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}"]
        if item.note:
            lines.append(rf"\par\footnotesize {_tex_escape(item.note)}")
        lines.append(r"\end{table*}")
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def to_csv(items: Sequence[Item]) -> str:
    """Render tables in long form: ``table,model,column,part,mean,std,n_seeds`` rows."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["table", "model", "column", "part", "mean", "std", "n_seeds"])
    for item in items:
        if isinstance(item, Omitted):
            continue
        for r in item.rows:
            for cell, col in zip(r.cells, item.columns, strict=True):
                if cell.text is not None:
                    writer.writerow([item.key, r.label, col.header, "text", cell.text, "", ""])
                    continue
                for part, v in zip(col.parts, cell.values, strict=True):
                    if v is not None:
                        writer.writerow(
                            [item.key, r.label, col.header, part, repr(v.mean), repr(v.std), v.n]
                        )
    return buf.getvalue()


# ---------------------------------------------------------------------------- pictures

PICTURE_SUFFIXES = (".png", ".gif")


def run_pictures(groups: Sequence[RunGroup]) -> list[tuple[str, list[Path]]]:
    """The pictures in every run's ``viz/`` folder (``python -m prediflow.viz``).

    Returns:
        ``(row label, files sorted by name)`` per run that has any, in the groups' order; the
        label gets the seed when a group has several runs.
    """
    out = []
    for group in groups:
        for run in group.runs:
            viz = run.path / "viz"
            files = sorted(
                f for f in viz.glob("*") if f.is_file() and f.suffix.lower() in PICTURE_SUFFIXES
            )
            if files:
                seed = run.config.get("seed")
                label = group.name if len(group.runs) == 1 else f"{group.name} (seed {seed})"
                out.append((label, files))
    return out


def pictures_markdown(entries: Sequence[tuple[str, Sequence[Path]]], base: Path) -> str:
    """A Markdown "Pictures" section: one line per run, links relative to ``base``.

    Args:
        entries: :func:`run_pictures`.
        base: the folder of the Markdown file (links must resolve from there).

    Returns:
        The section, or ``""`` without pictures.
    """
    if not entries:
        return ""
    lines = [
        "### Pictures",
        "",
        "Predictions on test windows (`python -m prediflow.viz <run>`): observed human black, "
        "truth green, samples in colours, robot grey, in the robot-base frame.",
        "",
    ]
    for label, files in entries:
        links = []
        for f in files:
            rel = Path(os.path.relpath(f.resolve(), base.resolve())).as_posix()
            links.append(f"[{f.name}]({quote(rel, safe='/=,')})")
        lines.append(f"- {label}: " + " · ".join(links))
    return "\n".join(lines) + "\n"
