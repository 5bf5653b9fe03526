"""Optuna studies of a sweep: the α/depth ablation and the SwiftDiff Pareto front.

A sweep run with ``hydra/sweeper=optuna`` (``docs/sweeps.md``) leaves
``<sweep dir>/optimization_results.yaml``, which names its study (``study_name``) and storage
(``storage``); :func:`prediflow.report.study_source.find_study` locates the study and
:func:`~prediflow.report.study_source.load_study` opens it read-only; this module draws and
tables its trials.

- A single-objective study (``hparams_search=alpha_depth``) gives ``study.png``: the objective
  against the continuous parameter (α, log scale) with one line per value of the discrete one
  (depth), the best trial starred, and the parameter importances
  (:func:`optuna.importance.get_param_importances`, Optuna's default PED-ANOVA evaluator; at
  least 2 complete trials are needed, fewer give a note instead). ``study.md`` holds the best
  trial, the importances and every complete trial.
- A multi-objective study (``hparams_search=swiftdiff_optuna``) gives ``pareto.png``: every
  complete trial in grey and the Pareto front (:attr:`optuna.Study.best_trials`) joined as a
  step line, on the first two objectives (val median ADE vs inference time); ``study.md``
  tables the front.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from prediflow.report.study_source import StudySource, load_study
from prediflow.report.style import LineStyle, legend_outside, readable_ticks, run_styles, wrap

#: A parameter with at most this many distinct values is drawn as one line per value.
MAX_GROUPS = 8

# Objective keys -> (axis label, factor from the stored unit to the shown one).
OBJECTIVE_AXES = {
    "val/ade_median": ("val median ADE (whole-pose L2, m)", 1.0),
    "val/ade_best": ("val best-of-N ADE (whole-pose L2, m)", 1.0),
    "val/ade_mean": ("val ADE of the sample mean (whole-pose L2, m)", 1.0),
    "timing/predictor_s": ("predictor inference time (ms)", 1e3),
    "timing/refiner_s": ("refiner inference time (ms)", 1e3),
    "timing/total_s": ("inference time (ms)", 1e3),
}


# Parameters of the shipped studies, in words (others are shown by their override key).
PARAM_LABELS = {
    "optim.alpha_scale": "α scale (optim.alpha_scale: times the estimated α)",
    "size.refiner.depth": "depth",
    "size.swiftdiff.depth": "depth",
    "size.swiftdiff.latent": "width",
}


# ------------------------------------------------------------------------ study contents


def complete_trials(study: Any) -> list[Any]:
    """The study's ``COMPLETE`` trials, by trial number."""
    from optuna.trial import TrialState

    return sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=_number)


def _number(trial: Any) -> int:
    return int(trial.number)


def trial_counts(study: Any) -> dict[str, int]:
    """``state name -> trials`` (``COMPLETE``, ``FAIL``, ``RUNNING``, ...)."""
    counts: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        counts[t.state.name] = counts.get(t.state.name, 0) + 1
    return counts


def objective_names(study: Any, objectives: Sequence[str]) -> list[str]:
    """One name per value of the study's trials (``objective <i>`` where none is recorded)."""
    n = len(study.directions)
    names = list(objectives)[:n]
    return names + [f"objective {i}" for i in range(len(names), n)]


def objective_axis(name: str) -> tuple[str, float]:
    """Axis label and unit factor of an objective (:data:`OBJECTIVE_AXES`, else as stored)."""
    return OBJECTIVE_AXES.get(name, (name, 1.0))


def importances(
    study: Any, index: int | None = None
) -> tuple[dict[str, float] | None, str | None]:
    """Parameter importances of the study (of its ``index``-th objective when several).

    Returns:
        ``(name -> importance share, None)``, or ``(None, why)`` with fewer than 2 complete
        trials or when Optuna cannot evaluate them; a note is returned next to the shares when
        Optuna warns that they are uninformative (too few trials).
    """
    import optuna

    n = len(complete_trials(study))
    if n < 2:
        return None, f"parameter importances need at least 2 complete trials (the study has {n})"
    target = None if index is None else (lambda t: t.values[index])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            shares = optuna.importance.get_param_importances(study, target=target)
        except (ValueError, RuntimeError) as err:
            return None, f"parameter importances could not be evaluated: {err}"
    if not shares:
        return None, "no parameter is shared by every complete trial"
    small = any("too small" in str(w.message) for w in caught)
    note = f"too few trials ({n}) for informative importances: shares are equal" if small else None
    return {k: float(v) for k, v in shares.items()}, note


def _distinct(trials: Sequence[Any], param: str) -> list[Any]:
    values = {t.params[param] for t in trials if param in t.params}
    return sorted(values, key=lambda v: (str(type(v)), v))


def choose_axes(trials: Sequence[Any]) -> tuple[str | None, str | None]:
    """The parameter on the x axis and the one drawn as one line per value.

    x: a float parameter (log-scale first), else an integer one, else the first parameter.
    Lines: another parameter with at most :data:`MAX_GROUPS` distinct values (categorical
    first), or None.
    """
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    dists: dict[str, Any] = {}
    for t in trials:
        for k, d in t.distributions.items():
            dists.setdefault(k, d)
    if not dists:
        return None, None

    def rank(item: tuple[str, Any]) -> tuple[int, str]:
        name, d = item
        if isinstance(d, FloatDistribution):
            return (0 if d.log else 1, name)
        return (3 if isinstance(d, CategoricalDistribution) else 2, name)

    x = min(dists.items(), key=rank)[0]
    rest = [(k, d) for k, d in dists.items() if k != x and len(_distinct(trials, k)) <= MAX_GROUPS]
    rest.sort(key=lambda kd: (not isinstance(kd[1], CategoricalDistribution), kd[0]))
    return x, rest[0][0] if rest else None


def _is_log(trials: Sequence[Any], param: str) -> bool:
    return any(bool(getattr(t.distributions.get(param), "log", False)) for t in trials)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


# ------------------------------------------------------------------------------ figures


def param_figure(study: Any, objectives: Sequence[str] = ()) -> Figure | None:
    """The single-objective study's figure: objective vs x per line parameter, importances.

    Left: one (colour, line style, marker) per value of the line parameter (depth), trials
    sorted by x (α, log scale when sampled on one), the best trial starred; the legend sits to
    the right of the axes. Right: the importances as horizontal bars, or a note with fewer
    than 2 complete trials.

    Returns:
        The figure (2 axes), or None without complete trials.
    """
    trials = complete_trials(study)
    if not trials:
        return None
    name = objective_names(study, objectives)[0]
    label, scale = objective_axis(name)
    x, group = choose_axes(trials)
    fig = Figure(figsize=(11.0, 3.8), layout="constrained")
    ax, ax_imp = fig.subplots(1, 2, width_ratios=(2.2, 1.0))
    if x is not None:
        _objective_lines(ax, trials, x, group, scale)
        best = study.best_trial
        if x in best.params:
            ax.plot(
                [best.params[x]],
                [best.value * scale],
                "*",
                color="gold",
                ms=16,
                mec="black",
                mew=0.8,
                label=f"best: trial {best.number} ({_fmt(best.value * scale)})",
                ls="",
            )
        ax.set_xlabel(PARAM_LABELS.get(x, x), fontsize=9)
    ax.set_ylabel(label, fontsize=9)
    ax.set_title(f"{study.study_name}: {name} per trial ({len(trials)} complete)", fontsize=9)
    readable_ticks(ax)
    legend_outside(ax)
    _importance_panel(ax_imp, *importances(study))
    return fig


def _objective_lines(
    ax: Axes, trials: Sequence[Any], x: str, group: str | None, scale: float
) -> None:
    """One line per value of ``group`` (a single line without one)."""
    values = _distinct(trials, group) if group is not None else [None]
    name = PARAM_LABELS.get(group, group) if group is not None else None
    labels = [f"{name} = {v}" if name is not None else "trials" for v in values]
    styles = run_styles(labels)
    for value, label in zip(values, labels, strict=True):
        pts = sorted(
            (t.params[x], t.value * scale)
            for t in trials
            if x in t.params and (group is None or t.params.get(group) == value)
        )
        if pts:
            ax.plot(*zip(*pts, strict=True), **styles[label].kwargs(), lw=1.3, ms=5, label=label)
    if _is_log(trials, x):
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())


def _importance_panel(ax: Axes, shares: Mapping[str, float] | None, note: str | None) -> None:
    """Horizontal bars of the importance shares, or the note when there are none."""
    ax.set_title("parameter importances\n(optuna, PED-ANOVA)", fontsize=9)
    if shares is None:
        ax.text(
            0.5,
            0.5,
            wrap(note or "no importances", 34),
            ha="center",
            va="center",
            fontsize=9,
            transform=ax.transAxes,
        )
        ax.set_axis_off()
        return
    names = list(shares)[::-1]  # largest on top
    ax.barh(names, [shares[k] for k in names], color="C0")
    for i, k in enumerate(names):
        ax.text(shares[k], i, f" {shares[k]:.2f}", va="center", fontsize=8)
    ax.set_xlim(0.0, 1.15)
    ax.set_xlabel("share of the objective's variation", fontsize=9)
    if note:
        ax.set_title(f"parameter importances (optuna, PED-ANOVA)\n{wrap(note, 44)}", fontsize=8)
    readable_ticks(ax)


def pareto_figure(study: Any, objectives: Sequence[str] = ()) -> Figure | None:
    """The multi-objective study's Pareto front on its first two objectives.

    Every complete trial is a grey dot; the Pareto-optimal ones (:attr:`optuna.Study.
    best_trials`) are joined in order of the first objective and labelled with their trial
    numbers. The legend sits to the right of the axes.

    Returns:
        The figure (1 axes), or None without complete trials.
    """
    trials = complete_trials(study)
    if not trials or len(study.directions) < 2:
        return None
    names = objective_names(study, objectives)
    (lx, sx), (ly, sy) = objective_axis(names[0]), objective_axis(names[1])
    front = sorted(study.best_trials, key=lambda t: (t.values[0], t.values[1]))
    numbers = {t.number for t in front}
    others = [t for t in trials if t.number not in numbers]
    fig = Figure(figsize=(8.5, 4.2), layout="constrained")
    ax = fig.subplots()
    if others:
        ax.plot(
            [t.values[0] * sx for t in others],
            [t.values[1] * sy for t in others],
            "o",
            color="0.6",
            ms=5,
            label=f"other trials ({len(others)})",
        )
    style = LineStyle("C3", "-", "D")
    ax.plot(
        [t.values[0] * sx for t in front],
        [t.values[1] * sy for t in front],
        **style.kwargs(),
        drawstyle="steps-post",
        ms=6,
        lw=1.3,
        label=f"Pareto front ({len(front)} trials)",
    )
    for t in front:
        ax.annotate(
            f"#{t.number}",
            (t.values[0] * sx, t.values[1] * sy),
            xytext=(4, 4),
            textcoords="offset points",
            fontsize=8,
        )
    ax.set_xlabel(f"{lx}, {study.directions[0].name.lower()}d", fontsize=9)
    ax.set_ylabel(f"{ly}, {study.directions[1].name.lower()}d", fontsize=9)
    extra = f"; objectives 3+ not drawn: {', '.join(names[2:])}" if len(names) > 2 else ""
    ax.set_title(f"{study.study_name}: {len(trials)} complete trials{extra}", fontsize=9)
    readable_ticks(ax)
    legend_outside(ax)
    return fig


# ----------------------------------------------------------------------------- markdown


def _with_unit(name: str, label: str) -> str:
    """``val/ade_median (whole-pose L2, m)``: the key with the unit of its axis label."""
    return f"{name} ({label.rsplit('(', 1)[1]}" if label.endswith(")") else name


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def study_markdown(study: Any, source: StudySource, figure: str | None) -> str:
    """``study.md``: the study's facts, its best trial or Pareto front, importances, trials."""
    trials = complete_trials(study)
    names = objective_names(study, source.objectives)
    counts = ", ".join(f"{v} {k.lower()}" for k, v in sorted(trial_counts(study).items()))
    directions = ", ".join(
        f"{d.name.lower()} {n}" for d, n in zip(study.directions, names, strict=True)
    )
    lines = [
        f"## Optuna study `{study.study_name}`",
        "",
        f"Storage `{source.storage}` (from {source.origin}); trials: {counts or 'none'}; "
        f"{directions}.",
        "",
    ]
    params = sorted({k for t in trials for k in t.params})
    axes = [objective_axis(n) for n in names]
    value_cols = [_with_unit(n, label) for n, (label, _) in zip(names, axes, strict=True)]

    def row(t: Any) -> list[str]:
        values = [_fmt(v * scale) for v, (_, scale) in zip(t.values, axes, strict=True)]
        return [str(t.number), *[_fmt(t.params.get(p, "-")) for p in params], *values]

    header = ["trial", *params, *value_cols]
    if not trials:
        lines.append("No complete trial yet.")
        return "\n".join(lines) + "\n"
    if len(study.directions) == 1:
        lines += ["### Best trial", "", *_table(header, [row(study.best_trial)]), ""]
        shares, note = importances(study)
        lines += _importance_lines(shares, note, "")
    else:
        front = sorted(study.best_trials, key=lambda t: tuple(t.values))
        lines += [
            f"### Pareto front ({len(front)} of {len(trials)} complete trials)",
            "",
            *_table(header, [row(t) for t in front]),
            "",
        ]
        for i, n in enumerate(names):
            lines += _importance_lines(*importances(study, i), f" for {n}")
    if figure:
        lines += [f"![{study.study_name}]({figure})", ""]
    ordered = sorted(trials, key=lambda t: tuple(t.values))
    lines += ["### Complete trials", "", *_table(header, [row(t) for t in ordered]), ""]
    return "\n".join(lines)


def _importance_lines(
    shares: Mapping[str, float] | None, note: str | None, what: str
) -> list[str]:
    lines = [f"### Parameter importances{what} (optuna, PED-ANOVA)", ""]
    if shares is None:
        return [*lines, f"{note}.", ""]
    lines += _table(["parameter", "importance"], [[k, f"{v:.3f}"] for k, v in shares.items()])
    return [*lines, *([f"\n{note}."] if note else []), ""]


@dataclass(frozen=True)
class StudyReport:
    """What :func:`write_study_report` wrote: the Markdown text and its files."""

    markdown: str
    files: list[Path]


def write_study_report(source: StudySource, out_dir: str | Path, plot: bool = True) -> StudyReport:
    """Read the study and write ``study.md`` and ``study.png`` / ``pareto.png`` into ``out_dir``.

    Args:
        source: the study (:func:`find_study`).
        out_dir: the report folder.
        plot: False writes ``study.md`` only.

    Raises:
        StudyError: the study cannot be read (:func:`load_study`).
    """
    from prediflow.report.plots import save_figure

    study = load_study(source)
    out_dir = Path(out_dir)
    files: list[Path] = []
    figure_name = None
    if plot:
        multi = len(study.directions) > 1
        fig = (pareto_figure if multi else param_figure)(study, source.objectives)
        if fig is not None:
            figure_name = "pareto.png" if multi else "study.png"
            files.append(save_figure(fig, out_dir / figure_name))
    text = study_markdown(study, source, figure_name)
    md = out_dir / "study.md"
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(text)
    return StudyReport(text, [md, *files])
