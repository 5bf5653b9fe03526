"""Validation curves from a run's Lightning CSV log, and the run's convergence verdict.

Lightning's ``CSVLogger`` writes ``<run>/csv/metrics.csv``: one row per logging call with the
columns ``epoch``, ``step`` and one column per logged key (empty where that call did not log
it). The refiner module logs ``val/ade_median`` (and the other B/M/W errors) after each
validation epoch; the predictor module logs only ``val/loss`` (its own training loss on the
validation windows, with a fixed noise generator), so predictor runs are judged on that.

The ``step`` Lightning writes is the 0-based index of the last optimiser step (a validation
after the first 2 steps is logged at step 1); curves here count optimiser steps *taken*
(``step + 1``), so the last validation of a run lands on its total number of steps.

One CSV may hold several fits: the stages of a multi-stage predictor (DLow's VAE then its
mapping, SwiftDiff's distillation) share the run's logger and each starts again at step 0, and a
run resumed from a checkpoint appends rows from the checkpoint's step on. A step that falls back
to 0 starts a new fit; one that falls back to ``k > 0`` is a resume and replaces the rows from
``k`` on. :func:`read_curve` returns the last fit: the model the run serves.
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prediflow.metrics.convergence import DEFAULT_MONITOR, plateau_verdict

log = logging.getLogger(__name__)

CSV_NAME = "metrics.csv"
REFINER_METRIC = "val/ade_median"
PREDICTOR_METRIC = "val/ade_mean"
# Predictor runs logged before the sample metrics existed have only their loss.
PREDICTOR_FALLBACK = "val/loss"


@dataclass(frozen=True)
class Curve:
    """One fit's validation curve.

    Attributes:
        metric: the logged key, e.g. ``val/ade_median``.
        steps: optimiser steps taken at each evaluation (ascending, unique).
        values: the metric at each step (may hold NaN).
        source: the CSV file it was read from.
    """

    metric: str
    steps: list[int]
    values: list[float]
    source: Path | None = None


@dataclass(frozen=True)
class CurveEntry:
    """What the report draws and prints for one run.

    Attributes:
        label: the run's config in words, e.g. ``TransFusion + PrediFlow, seed 0``.
        run_dir: the run directory.
        curve: its validation curve, or None if the run left none.
        verdict: its convergence verdict
            (:func:`prediflow.metrics.convergence.plateau_verdict`).
        family: the panel it is drawn in (:func:`prediflow.report.style.family_of`); empty
            for one panel per metric.
    """

    label: str
    run_dir: Path
    curve: Curve | None
    verdict: dict[str, Any]
    family: str = ""


def val_metric(config: Mapping[str, Any]) -> str:
    """The validation key a run is judged on: median ADE for refiners, val loss for predictors."""
    refiner = str(config.get("refiner") or "none").lower()
    return PREDICTOR_METRIC if refiner == "none" else REFINER_METRIC


def predictor_metric(run_dir: str | Path) -> str:
    """A predictor run's key: the ADE of its val sample mean (the CPU recipe's plateau monitor),
    or ``val/loss`` for runs that logged no sample metrics."""
    path = find_metrics_csv(run_dir)
    if path is None:
        return PREDICTOR_METRIC
    with open(path, newline="") as f:
        header = next(csv.reader(f), [])
    return PREDICTOR_METRIC if PREDICTOR_METRIC in header else PREDICTOR_FALLBACK


def stage_metric(pcfg: Mapping[str, Any] | None, run_dir: str | Path) -> str:
    """The val key a predictor stage is judged on: the metric its own plateau stop watched.

    That is ``predictor.train.plateau.monitor`` (e.g. a distilled student's ``val/loss``), or
    :data:`~prediflow.metrics.convergence.DEFAULT_MONITOR` for a plateau stop that names no
    monitor (what :class:`~prediflow.lit.plateau.PlateauStop` then watches); a stage with no
    plateau stop is judged on :func:`predictor_metric`.
    """
    train = (pcfg or {}).get("train")
    plateau = train.get("plateau") if isinstance(train, Mapping) else None
    if not isinstance(plateau, Mapping):
        return predictor_metric(run_dir)
    return str(plateau.get("monitor") or DEFAULT_MONITOR)


def find_metrics_csv(run_dir: str | Path) -> Path | None:
    """The CSV log of a run directory, or None if it has none.

    ``<run>/csv/metrics.csv`` when present; else the newest of ``<run>/csv/*/metrics.csv`` (a
    versioned logger) and ``<run>/<stage>/csv/metrics.csv`` (a predictor trained without the
    run's logger logs each stage under its own folder; the newest is the last stage).
    """
    run_dir = Path(run_dir)
    main = run_dir / "csv" / CSV_NAME
    if main.is_file():
        return main
    patterns = (f"csv/*/{CSV_NAME}", f"*/csv/{CSV_NAME}")
    found = [p for pattern in patterns for p in run_dir.glob(pattern) if p.is_file()]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def _number(text: str | None) -> float | None:
    """A CSV cell as a float (NaN kept), or None if empty or not a number."""
    if text is None or not text.strip():
        return None
    try:
        return float(text)
    except ValueError:
        return None


def split_fits(rows: Iterable[tuple[int, float | None]]) -> list[list[tuple[int, float]]]:
    """Split logged ``(step, value or None)`` rows, in file order, into fits.

    Args:
        rows: every row's Lightning step and the metric's value (None where not logged).

    Returns:
        One list of ``(step, value)`` per fit, in order, each sorted by step with one value per
        step (the last logged); a resume's rows replace those from its first step on.
    """
    fits: list[dict[int, float]] = [{}]
    prev: int | None = None
    for step, value in rows:
        if prev is not None and step < prev:
            if step == 0:
                fits.append({})
            else:
                fits[-1] = {s: v for s, v in fits[-1].items() if s < step}
        prev = step
        if value is not None:
            fits[-1][step] = value
    return [sorted(f.items()) for f in fits]


def read_curves(path: str | Path, metric: str) -> list[Curve] | None:
    """Every fit's curve of ``metric`` in a Lightning CSV log.

    Args:
        path: a ``metrics.csv`` file or a run directory (see :func:`find_metrics_csv`).
        metric: the column, e.g. ``val/ade_median``.

    Returns:
        The curves of the fits that logged ``metric``, in order; None if there is no CSV, it
        cannot be read, it lacks the ``step`` or ``metric`` column, or no row has a value.
    """
    path = Path(path)
    csv_path = find_metrics_csv(path) if path.is_dir() else path
    if csv_path is None or not csv_path.is_file():
        return None
    try:
        with csv_path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if not reader.fieldnames or not {"step", metric} <= set(reader.fieldnames):
                return None
            rows = []
            for row in reader:
                step = _number(row.get("step"))
                if step is not None and math.isfinite(step):
                    rows.append((int(step), _number(row.get(metric))))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        log.warning("cannot read %s: %s", csv_path, err)
        return None
    curves = [
        Curve(metric, [s + 1 for s, _ in fit], [v for _, v in fit], csv_path)
        for fit in split_fits(rows)
        if fit
    ]
    return curves or None


def read_curve(path: str | Path, metric: str) -> Curve | None:
    """The last fit's curve of ``metric`` (see :func:`read_curves`), or None."""
    curves = read_curves(path, metric)
    return curves[-1] if curves else None


def curve_verdict(
    curve: Curve | None,
    metric: str,
    window_frac: float = 0.25,
    tol: float = 0.01,
    where: str | Path | None = None,
) -> dict[str, Any]:
    """The plateau verdict of a curve; for no curve, a ``plateau=False`` verdict saying why."""
    if curve is None:
        verdict = plateau_verdict([], [], window_frac, tol, metric=metric)
        return verdict | {"reason": f"no {metric} in a CSV log under {where or 'the run'}"}
    return plateau_verdict(curve.steps, curve.values, window_frac, tol, metric=metric)


def run_convergence(
    run_dir: str | Path, metric: str, window_frac: float = 0.25, tol: float = 0.01
) -> dict[str, Any]:
    """The convergence verdict of a run directory's CSV log (the ``convergence`` block).

    Args:
        run_dir: the run directory (``metrics.json``'s folder).
        metric: the validation key, ``val/ade_median`` (refiners) or ``val/loss`` (predictors).
        window_frac: the final fraction of training that must bring no improvement.
        tol: the relative improvement below which the curve is flat.

    Returns:
        :func:`prediflow.metrics.convergence.plateau_verdict`'s dict for the last fit.
    """
    return curve_verdict(read_curve(run_dir, metric), metric, window_frac, tol, where=run_dir)


def learning_curves(groups: Sequence[Any]) -> list[CurveEntry]:
    """One :class:`CurveEntry` per run of the report's groups.

    The verdict is the run's ``metrics.json`` ``convergence`` block when it has one (runs written
    before it existed get it computed from their CSV log now).

    Args:
        groups: :class:`prediflow.report.runs.RunGroup` s.

    Returns:
        The entries, group by group, seed by seed.
    """
    from prediflow.report.style import family_of

    entries = []
    for group in groups:
        for run in group.runs:
            stored = run.metrics.get("convergence")
            metric = stored.get("metric") if isinstance(stored, dict) else None
            metric = metric or val_metric(run.config)
            if metric == PREDICTOR_METRIC:
                metric = predictor_metric(run.path)
            curve = read_curve(run.path, metric)
            if not isinstance(stored, dict):
                stored = curve_verdict(curve, metric, where=run.path)
            seed = run.config.get("seed")
            label = group.name if seed is None else f"{group.name}, seed {seed}"
            entries.append(CurveEntry(label, run.path, curve, stored, family_of(run.config)))
    return entries


def _fmt(x: Any, spec: str = "g") -> str:
    return "?" if x is None else format(x, spec)


def verdict_line(label: str, verdict: Mapping[str, Any]) -> str:
    """One line for a run's verdict, e.g. ``X: plateau yes from step 600 (...)``."""
    metric = verdict.get("metric") or "val"
    n = verdict.get("n_points", 0)
    tol = float(verdict.get("tol") or 0.01)
    if verdict.get("reason"):
        return f"{label}: plateau no, undecided ({verdict['reason']}; {n} evaluations of {metric})"
    rel = verdict.get("rel_change")
    gain = "?" if rel is None else f"{100 * rel:+.2f} %"
    best = _fmt(verdict.get("best"), ".4g")
    detail = (
        f"best {metric} {best} at step {_fmt(verdict.get('best_step'))}"
        f", last-quarter gain {gain} (tol {100 * tol:g} %), {n} evaluations to step"
        f" {_fmt(verdict.get('last_step'))}"
    )
    if verdict.get("plateau"):
        return f"{label}: plateau yes from step {_fmt(verdict.get('plateau_step'))} ({detail})"
    return f"{label}: plateau no, still improving ({detail})"
