"""The paper's tables from run groups, rendered as Markdown, LaTeX (booktabs) or CSV.

Tables (see ``docs/report.md``; the table model and its headers' vocabulary are in
:mod:`prediflow.report.cells`, the run selection in :mod:`prediflow.report.selection`, the
renderers in :mod:`prediflow.report.render`):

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
- the breakdown tables (events, extras, horizon, calibration): :mod:`prediflow.report.breakdowns`.

``tables.md`` ends with a "Pictures" section linking the PNG strips and GIFs that
``python -m prediflow.viz`` left in each run's ``viz/`` folder
(:func:`prediflow.report.pictures.pictures_markdown`).

A table whose runs are missing becomes an :class:`Omitted` entry (one line in the output), never
an exception. Numbers of several seeds print as ``mean ± std``.
"""

from __future__ import annotations

from collections.abc import Sequence

from prediflow.report.breakdowns import (
    table_calibration,
    table_events,
    table_extras,
    table_horizon,
    table_training,
)
from prediflow.report.cells import (
    METRICS,
    PARTS,
    WHOLE_POSE,
    Cell,
    Column,
    Item,
    Omitted,
    Row,
    Table,
    bmw_cells,
    bmw_columns,
    has_bmw,
    join_notes,
    units_note,
)
from prediflow.report.runs import RunGroup, Stat, configs_match, predictor_name
from prediflow.report.selection import (
    bmw_metrics,
    config_value,
    getter,
    group_row,
    inference_time,
    matches,
    predictor_rank,
    predictor_source,
    refiner_of,
    refiner_rank,
)

AGG_LABELS = {
    "all": "Adding individual residuals (full stochasticity)",
    "mean": "Adding mean of residuals (robustness)",
}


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
    chosen = [g for g in groups if matches(g, refiner, robot_cond, agg)]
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
        bmw_columns(metrics),
        note=join_notes(
            "Improvement = (predictor - refiner) / predictor x 100; bold = improved.",
            units_note(metrics),
        ),
    )
    for g in chosen:
        source = predictor_source(g, groups, split)
        if source is None:
            continue
        pred_get, _ = source
        ref_get = getter(g, f"{split}/")
        table.rows.append(
            Row(predictor_name(g.config), bmw_cells(pred_get, metrics), section=bool(table.rows))
        )
        table.rows.append(group_row(g, bmw_cells(ref_get, metrics)))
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
    cols = [Column("Inference Time (s)", fmt=".4g"), *bmw_columns(metrics)]
    with_metrics = [g for g in groups if has_bmw(getter(g, f"{split}/"))]
    if not with_metrics:
        return Omitted("comparison", title, f"no run reports {split} metrics")
    table = Table("comparison", title, cols)
    preds = sorted((g for g in with_metrics if refiner_of(g) == "none"), key=predictor_rank)
    refs = sorted(
        (g for g in with_metrics if refiner_of(g) != "none"),
        key=lambda g: (
            refiner_rank(g),
            predictor_rank(g),
            str(config_value(g, "agg", "mean")) != "mean",
            g.name,
        ),
    )
    for g in preds:
        table.rows.append(
            group_row(
                g,
                [Cell((inference_time(g),)), *bmw_cells(getter(g, f"{split}/"), metrics)],
            )
        )
    # Predictors without their own run, and the predictor-only baselines, from baselines blocks.
    seen = {config_value(g, "predictor") for g in preds}
    base_rows: list[Row] = []
    knn_rows: list[Row] = []
    if split == "test":
        # A predictor's baseline blocks depend on its seed: each is taken from the group with the
        # most seeds (stable sort: the first such group), so its row averages what model rows do.
        for g in most_seeds_first(refs):
            pred = config_value(g, "predictor")
            if pred in seen or not g.has_prefix("baselines/predictor/"):
                continue
            seen.add(pred)
            table.rows.append(
                Row(
                    predictor_name(g.config),
                    [
                        Cell((g.get("timing/predictor_s"),)),
                        *bmw_cells(getter(g, "baselines/predictor/"), metrics),
                    ],
                )
            )
        # The constant-pose baseline does not depend on the predictor: one row.
        for g in [*refs, *preds]:
            get = getter(g, "baselines/last_frame/")
            if has_bmw(get):
                base_rows.append(
                    Row(
                        "Constant pose (last observed frame held)",
                        [Cell((None,)), *bmw_cells(get, metrics)],
                    )
                )
                break
        knn_rows = _knn_rows([*refs, *preds], metrics)
        base_rows.extend(knn_rows)
        done: set[object] = set()
        for g in most_seeds_first([*refs, *preds]):
            pred = config_value(g, "predictor")
            if pred in done:
                continue
            name = predictor_name(g.config)
            for block, label in (("sample_mean", "sample mean"), ("shrink", "shrunk toward mean")):
                get = getter(g, f"baselines/{block}/")
                if not has_bmw(get):
                    continue
                done.add(pred)
                factor = get("shrink_factor")
                if factor is not None:
                    if factor.mean in (0.0, 1.0):
                        continue  # the sample mean's row (0) or the predictor's own row (1)
                    label += f" (factor {factor.mean:.2f})"
                base_rows.append(Row(f"{name} {label}", [Cell((None,)), *bmw_cells(get, metrics)]))
    for i, r in enumerate(base_rows):
        r.section = i == 0 and bool(table.rows)
    table.rows.extend(base_rows)
    for i, g in enumerate(refs):
        table.rows.append(
            group_row(
                g,
                [Cell((inference_time(g),)), *bmw_cells(getter(g, f"{split}/"), metrics)],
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
    notes.append(units_note(metrics))
    table.note = " ".join(notes)
    return table


def most_seeds_first(groups: Sequence[RunGroup]) -> list[RunGroup]:
    """``groups`` ordered by their number of runs (seeds), most first; ties keep their order."""
    return sorted(groups, key=lambda g: -len(g.runs))


def _knn_rows(groups: Sequence[RunGroup], metrics: Sequence[str] = METRICS) -> list[Row]:
    """The kNN reference rows (its K samples, then their mean), once per distinct K.

    The reference depends on the data and K only, not on the predictor: the first run reporting
    ``baselines/knn/`` for a K gives its rows. Runs written before the reference have none.
    """
    rows: list[Row] = []
    seen: set[object] = set()
    for g in groups:
        get = getter(g, "baselines/knn/")
        if not has_bmw(get):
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
                [Cell((None,)), *bmw_cells(get, metrics)],
                compare=False,
            )
        )
        mean_get = getter(g, "baselines/knn_mean/")
        if has_bmw(mean_get):
            rows.append(
                Row(
                    f"kNN reference mean (of the {tag}futures)",
                    [Cell((None,)), *bmw_cells(mean_get, metrics)],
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
    flows = [g for g in groups if refiner_of(g) == "flow"]

    pairs = []
    for g_all in flows:
        if str(config_value(g_all, "agg")) != "all":
            continue
        for g_mean in flows:
            if str(config_value(g_mean, "agg", "mean")) == "mean" and configs_match(
                g_mean.config, g_all.config, ignore=("agg",)
            ):
                pairs.append((g_all, g_mean))
    if not pairs:
        return Omitted(
            "aggregation", title, "needs flow-refiner runs with both agg=mean and agg=all"
        )
    has_apd = any(g.get(f"{split}/apd") is not None for pair in pairs for g in pair)
    metrics = bmw_metrics(groups)
    cols = [Column("Aggregation", ("text",), bold_min=False), *bmw_columns(metrics)]
    if has_apd:
        # Higher APD means more diverse, not better: never bolded.
        cols.append(Column(f"APD ({WHOLE_POSE})", bold_min=False))
    table = Table("aggregation", title, cols, note=units_note(metrics))
    for g_all, g_mean in pairs:
        first = len(table.rows)
        source = predictor_source(g_mean, groups, split)
        if source is not None:
            get = source[0]
            cells = [Cell(text="N/A"), *bmw_cells(get, metrics)]
            if has_apd:
                cells.append(Cell((get("apd"),)))
            table.rows.append(
                Row(predictor_name(g_mean.config), cells, section=bool(first), compare=False)
            )
        for i, g in enumerate((g_all, g_mean)):
            get = getter(g, f"{split}/")
            cells = [
                Cell(text=AGG_LABELS[str(config_value(g, "agg", "mean"))]),
                *bmw_cells(get, metrics),
            ]
            if has_apd:
                cells.append(Cell((get("apd"),)))
            table.rows.append(group_row(g, cells, section=i == 0 and len(table.rows) > 0))
    table.bold_best()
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
        table_training(groups, split),
    ]
