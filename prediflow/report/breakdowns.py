"""Breakdown tables: per event type, diversity and penetration, per horizon, calibration.

- ``events``: median ADE / FDE per event type (``<split>/group/<event>/<metric>`` keys).
- ``extras``: APD, human-robot penetration rate and the refiner's residual spread.
- ``horizon``: B/M/W error at each horizon (``<split>/<metric>_<h>s_<best|median|worst>`` keys).
- ``training``: wall time and convergence (steps run, best step, last-quarter gain) of each
  run and of the predictor stages it trained (``wall_s``, ``convergence*`` keys).
- ``calibration``: energy score, coverage of the truth by the samples' central 50 % ball (overall
  and per horizon) and the rank histogram's distance from flat, for every run and for its
  predictor alone (``<split>/energy_score``, ``coverage*``, ``rank_hist_<j>`` keys;
  :mod:`prediflow.metrics.calibration`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from prediflow.report.cells import (
    METRIC_LABELS,
    METRICS,
    PARTS,
    UNITS_NOTE,
    WHOLE_POSE,
    Cell,
    Column,
    Getter,
    Item,
    Omitted,
    Row,
    Table,
    unit_label,
)
from prediflow.report.runs import RunGroup, Stat, predictor_name
from prediflow.report.selection import (
    config_value,
    getter,
    group_row,
    predictor_rank,
    predictor_source,
    refiner_of,
    refiner_rank,
)

# A horizon key: "<metric>_<seconds>s_<part>", e.g. "fde_0.5s_best".
HORIZON_RE = re.compile(r"^(?P<metric>.+?)_(?P<h>\d+(\.\d+)?)s_(?P<part>best|median|worst)$")
EVENT_METRICS = ("ade_median", "ade_worst", "fde_median")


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
            group_row(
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
        table.rows.append(group_row(g, [Cell((g.get(f"{split}/{k}"),)) for k, _, _ in present]))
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
                group_row(g, [Cell(tuple(h.get(k, {}).get(p) for p in PARTS)) for k in cols_keys])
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
    seen: set[object] = {config_value(g, "predictor") for g in runs if refiner_of(g) == "none"}
    for g in sorted(runs, key=predictor_rank):
        source = predictor_source(g, groups, split) if refiner_of(g) != "none" else None
        pred = config_value(g, "predictor")
        if source is None or pred in seen or source[0]("energy_score") is None:
            continue
        seen.add(pred)
        table.rows.append(Row(f"{predictor_name(g.config)} (predictor alone)", cells(source[0])))
    refs = sorted(
        runs, key=lambda g: (refiner_of(g) != "none", refiner_rank(g), predictor_rank(g), g.name)
    )
    for i, g in enumerate(refs):
        row = group_row(g, cells(getter(g, f"{split}/")), section=i == 0 and bool(table.rows))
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


def _scaled(stat: Stat | None, factor: float) -> Stat | None:
    return None if stat is None else Stat(stat.mean * factor, stat.std * factor, stat.n)


def table_training(groups: Sequence[RunGroup], split: str = "test") -> Item:
    """Wall time and convergence of every run: the cost of a row and whether it sat at its plateau.

    Per run (mean over seeds): the job's wall time (``wall_s``: setup, every stage it trained,
    evaluation), the refiner's optimiser steps run and its best val step with the relative
    gain of its best val metric over the last quarter of training (``convergence``; below
    ``tol``, 1 %, is a plateau), and the same steps for the predictor's stages this
    cache trained (``convergence_stages``: the teacher, then the predictor or student).

    Args:
        groups: run groups.
        split: unused (the same for every split); kept for the table builders' signature.

    Returns:
        The table, or :class:`Omitted` if no run reports ``wall_s``.
    """
    title = "Training: wall time and convergence"
    runs = [g for g in groups if g.get("wall_s") is not None]
    if not runs:
        return Omitted("training", title, "no run reports wall_s")
    steps = ("last", "best")
    cols = [
        Column("Wall time (min)", fmt=".1f", bold_min=False),
        Column("Refiner steps run / best", parts=steps, fmt=".0f", bold_min=False),
        Column("Refiner last-quarter gain (%)", fmt=".2f", bold_min=False),
        Column("Teacher steps run / best", parts=steps, fmt=".0f", bold_min=False),
        Column("Predictor steps run / best", parts=steps, fmt=".0f", bold_min=False),
    ]

    def stage(g: RunGroup, prefix: str) -> Cell:
        return Cell((g.get(f"{prefix}/last_step"), g.get(f"{prefix}/best_step")))

    table = Table("training", title, cols)
    for g in sorted(runs, key=lambda g: (refiner_of(g) != "none", refiner_rank(g), g.name)):
        cells = [
            Cell((_scaled(g.get("wall_s"), 1 / 60),)),
            stage(g, "convergence"),
            Cell((_scaled(g.get("convergence/rel_change"), 100.0),)),
            stage(g, "convergence_stages/teacher"),
            stage(g, "convergence_stages/predictor"),
        ]
        table.rows.append(group_row(g, cells))
    table.note = (
        "Wall time: the whole job (setup, the stages it trained, evaluation), on the machine and "
        "threads of each run's metrics.json timing; a job that read a cached predictor did not "
        "pay for it, and a rerun that found its model finished reports only its evaluation. "
        "Steps: optimiser steps run and the step of the best val value. "
        "Last-quarter gain: how much the last quarter of the run's steps lowered the best val "
        "value, relative (negative: it never got below the earlier best); below 1 % is a "
        "plateau by the project's rule."
    )
    return table
