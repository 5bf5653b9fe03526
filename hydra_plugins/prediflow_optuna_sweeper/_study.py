"""The study behind ``hydra/sweeper=optuna``: storage, resumption, ask/launch/tell, results.

Resumption (a stored study, i.e. ``storage`` set): ``n_trials`` is the study's total of
``COMPLETE`` trials, so rerunning the same command finishes an interrupted study, and raising
``n_trials`` by k runs k more. Before asking, a sweep

- marks the trials left ``RUNNING`` (their sweep was killed) ``FAIL`` and enqueues their
  parameters, so the interrupted trials are the next ones run. Two sweeps of one study at the
  same time would therefore fail each other's running trials: run one at a time;
- offsets the sampler's ``seed`` by the number of stored trials, so the random start-up draws of
  a resumed study do not repeat those of the first run.

Each invocation launches at most ``n_trials`` minus the complete trials. A trial whose job
raises is told ``FAIL`` and the sweep stops once its batch is told (the error surfaces as with
Hydra's basic sweeper); a non-finite objective is told ``FAIL`` and the sweep goes on, and a
rerun replaces it. ``<sweep dir>/optimization_results.yaml`` is rewritten from the whole study.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import optuna
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.utils import JobReturn
from hydra.utils import instantiate
from omegaconf import ListConfig, OmegaConf
from optuna.distributions import BaseDistribution, CategoricalDistribution
from optuna.storages import BaseStorage, JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.study import Study, StudyDirection
from optuna.trial import FrozenTrial, Trial, TrialState

from hydra_plugins.prediflow_optuna_sweeper._search_space import as_override, split

log = logging.getLogger(__name__)

JOURNAL = "journal://"
RESULTS = "optimization_results.yaml"


def make_storage(url: str | None) -> str | BaseStorage | None:
    """Optuna storage for ``hydra.sweeper.storage``; creates the folder of a file storage.

    ``journal:///abs/path.log`` (or ``journal://rel/path.log``) is Optuna's journal file, which
    needs no database and locks with a symlink, so it works on NFS and other shared cluster
    filesystems where sqlite's locks do not. Any other string is an RDB URL (sqlite, PostgreSQL,
    MySQL) handed to Optuna; ``None`` keeps the study in memory.
    """
    if not url:
        return None
    if url.startswith(JOURNAL):
        path = Path(url[len(JOURNAL) :])
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    if url.startswith("sqlite:///"):
        db = url[len("sqlite:///") :].split("?", 1)[0]
        if db and db != ":memory:":
            Path(db).parent.mkdir(parents=True, exist_ok=True)
    return url


def directions_of(direction: Any, directions: Any) -> list[str]:
    """One direction name per objective from ``direction`` (str or list) or ``directions``."""
    if direction is not None and directions is not None:
        raise ValueError("give hydra.sweeper.direction or hydra.sweeper.directions, not both")
    d = directions if directions is not None else direction
    if d is None:
        d = "minimize"
    names = [str(x) for x in d] if isinstance(d, ListConfig | list | tuple) else [str(d)]
    bad = [n for n in names if n not in ("minimize", "maximize")]
    if not names or bad:
        raise ValueError(f"hydra.sweeper.direction: expected minimize or maximize, got {names}")
    return names


def _name(d: StudyDirection) -> str:
    return "minimize" if d == StudyDirection.MINIMIZE else "maximize"


GRID_SAMPLER = "hydra_plugins.prediflow_optuna_sweeper._study.AskTellGridSampler"


class AskTellGridSampler(optuna.samplers.GridSampler):
    """Optuna's grid sampler for an ask-and-tell loop.

    Optuna's ``GridSampler.after_trial`` calls ``study.stop()`` when the grid is used up, which
    only works inside ``study.optimize`` and raises from ``study.tell``. This sweeper does not use
    ``optimize``: it counts trials itself and refuses more of them than the grid has points
    (:func:`run_study`). So the stop is left out.
    """

    def after_trial(
        self,
        study: Study,
        trial: FrozenTrial,
        state: TrialState,
        values: Sequence[float] | None,
    ) -> None:
        """Nothing: the sweeper, not ``study.stop()``, ends the loop."""


def grid_of(space: dict[str, BaseDistribution]) -> dict[str, list[Any]]:
    """The ``search_space`` of a grid sampler: each parameter's choices.

    Raises:
        ValueError: naming a parameter that is not a ``choice`` (a grid needs finite values).
    """
    grid = {}
    for name, dist in space.items():
        if not isinstance(dist, CategoricalDistribution):
            raise ValueError(
                f"hydra.sweeper.params {name}: the grid sampler needs a choice(...) of values, "
                f"got {dist}"
            )
        grid[name] = list(dist.choices)
    return grid


def grid_size(grid: dict[str, list[Any]]) -> int:
    """The number of points of a grid: the product of its parameters' choice counts."""
    return math.prod(len(values) for values in grid.values())


def open_study(
    settings: dict[str, Any], space: dict[str, BaseDistribution] | None = None
) -> Study:
    """Create or load the study, check its directions, re-queue interrupted trials, seed.

    ``space`` (the sweep's distributions) is needed by the grid sampler only, whose
    ``search_space`` it becomes (:func:`grid_of`).
    """
    storage = make_storage(settings["storage"])
    name = settings["study_name"]
    if storage is not None and not name:
        raise ValueError("hydra.sweeper.study_name is needed to store (and resume) a study")
    directions = directions_of(settings["direction"], settings["directions"])
    study = optuna.create_study(
        storage=storage, study_name=name, directions=directions, load_if_exists=True
    )
    stored = [_name(d) for d in study.directions]
    if stored != directions:
        raise ValueError(
            f"study {name!r} in {settings['storage']} has directions {stored}, "
            f"hydra.sweeper.direction asks for {directions}"
        )
    sampler_cfg = settings["sampler"]
    grid = sampler_cfg is not None and sampler_cfg.get("_target_") == GRID_SAMPLER
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        log.warning("trial %d was left running by an interrupted sweep: re-queueing", t.number)
        study.tell(t.number, state=TrialState.FAIL)
        study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
    if sampler_cfg is not None:
        # null keys take Optuna's own default (it changed between Optuna 4 and 5).
        if OmegaConf.is_config(sampler_cfg):
            sampler_cfg = OmegaConf.to_container(sampler_cfg, resolve=True)
        kwargs = {k: v for k, v in dict(sampler_cfg).items() if v is not None}
        # Not the grid's seed: it fixes the order of the grid's points, which the stored
        # trials' grid ids index, so it must stay the same when a study resumes.
        if "seed" in kwargs and not grid:
            kwargs["seed"] = int(kwargs["seed"]) + len(study.trials)
        if kwargs.get("_target_") == GRID_SAMPLER:
            if space is None:
                raise ValueError("the grid sampler needs the sweep's params to know its grid")
            kwargs["search_space"] = grid_of(space)
            kwargs["_convert_"] = "all"  # plain lists, not ListConfig
        study.sampler = instantiate(kwargs)
    return study


def check_space(study: Study, space: dict[str, BaseDistribution]) -> None:
    """Refuse a search space that the stored study's trials cannot share.

    Optuna lets a parameter's numeric range change between trials, but not its kind, its log
    scale or a categorical's choices; checking first fails before any trial is created (a failed
    ``ask`` would leave a trial ``RUNNING``).

    Raises:
        ValueError: naming the parameter, with the stored and the new distribution.
    """
    stored: dict[str, BaseDistribution] = {}
    for t in study.get_trials(deepcopy=False):
        stored.update(t.distributions)
    for name, new in space.items():
        old = stored.get(name)
        if old is None:
            continue
        same = type(old) is type(new) and (
            old == new if isinstance(old, CategoricalDistribution) else old.log == new.log
        )
        if not same:
            raise ValueError(
                f"hydra.sweeper.params {name}: study {study.study_name!r} stores {old}, the "
                f"config asks for {new}; keep the stored kind, log scale and choices, or give "
                "the new search space its own hydra.sweeper.study_name"
            )


def _values(ret: JobReturn, n_objectives: int) -> list[float]:
    """The objective values a job returned (raises what the job raised)."""
    value = ret.return_value
    seq = isinstance(value, Sequence | ListConfig) and not isinstance(value, str)
    values = list(value) if seq else [value]
    if value is None or len(values) != n_objectives:
        raise ValueError(
            f"the task returned {value!r}; the study has {n_objectives} objective(s): return "
            "one float per direction (is optimized_metric set?)"
        )
    return [float(v) for v in values]


def _runs(trials: list[Trial]) -> list[list[Trial]]:
    """Trials split into runs of consecutive numbers (one launch each: job number = trial)."""
    runs: list[list[Trial]] = []
    for t in trials:
        if runs and runs[-1][-1].number + 1 == t.number:
            runs[-1].append(t)
        else:
            runs.append([t])
    return runs


def write_results(study: Study, settings: dict[str, Any], sweep_dir: Path) -> Path | None:
    """Write the best trial (or the Pareto front) of the whole study to ``optimization_results``.

    Returns:
        The file written, or ``None`` when the study has no complete trial yet.
    """
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        return None
    results: dict[str, Any] = {
        "name": "optuna",
        "study_name": study.study_name,
        "storage": settings["storage"],
        "directions": [_name(d) for d in study.directions],
        "n_complete": len(complete),
    }
    objectives = settings["objectives"]
    if OmegaConf.is_config(objectives):
        objectives = OmegaConf.to_container(objectives, resolve=True)
    if objectives is not None:
        seq = isinstance(objectives, list | tuple)
        results["objectives"] = [str(o) for o in objectives] if seq else [str(objectives)]
    if len(study.directions) > 1:
        results["solutions"] = [
            {"number": t.number, "params": t.params, "values": list(t.values)}
            for t in sorted(study.best_trials, key=lambda t: t.number)
        ]
    else:
        best: FrozenTrial = study.best_trial
        results |= {"best_number": best.number, "best_params": best.params}
        results["best_value"] = best.value
    path = sweep_dir / RESULTS
    path.parent.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(OmegaConf.create(results), path)
    return path


def run_study(sweeper: Any, arguments: list[str]) -> list[Sequence[JobReturn]]:
    """Ask, launch and tell batches of ``n_jobs`` trials until ``n_trials`` are complete.

    Args:
        sweeper: the ``OptunaSweeper`` after ``setup`` (settings, config, launcher, context).
        arguments: the command line's overrides (fixed values or sweeps; they win over params).

    Returns:
        The launcher's job returns, one sequence per launch.
    """
    settings, config = sweeper.settings, sweeper.config
    n_trials, n_jobs = int(settings["n_trials"]), int(settings["n_jobs"])
    if n_trials < 0 or n_jobs < 1:
        raise ValueError(
            f"hydra.sweeper: need n_trials >= 0 and n_jobs >= 1, got {n_trials} and {n_jobs}"
        )
    params = settings["params"] or {}
    parser = OverridesParser.create(config_loader=sweeper.hydra_context.config_loader)
    lines = [f"{k}={v}" for k, v in params.items()] + list(arguments)
    fixed, space = split(parser.parse_overrides(lines))
    if not space:
        raise ValueError("hydra.sweeper.params has no sweep (interval, range or choice)")

    sweep_dir = Path(config.hydra.sweep.dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(config, sweep_dir / "multirun.yaml")

    study = open_study(settings, space)
    check_space(study, space)
    if isinstance(study.sampler, AskTellGridSampler):
        points = grid_size(grid_of(space))
        if n_trials > points:
            raise ValueError(
                f"hydra.sweeper.n_trials={n_trials} is more than the grid's {points} points "
                "(each is run once)"
            )
    n_obj = len(study.directions)
    done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    todo = max(0, n_trials - done)
    log.info(
        "study %s: %d of %d trials complete, running %d", study.study_name, done, n_trials, todo
    )
    returns: list[Sequence[JobReturn]] = []
    try:
        while todo > 0:
            trials = [study.ask(space) for _ in range(min(n_jobs, todo))]
            todo -= len(trials)
            error = _run_batch(sweeper, study, trials, fixed, n_obj, returns)
            if error is not None:
                raise error
    finally:
        path = write_results(study, settings, sweep_dir)
        if path is not None:
            log.info("best trial(s) of the whole study written to %s", path)
    return returns


def _run_batch(
    sweeper: Any,
    study: Study,
    trials: list[Trial],
    fixed: list[str],
    n_obj: int,
    returns: list[Sequence[JobReturn]],
) -> Exception | None:
    """Launch one batch, tell every trial; return the first job error (``None`` if none)."""
    overrides = {
        t.number: fixed + [as_override(k, v) for k, v in t.params.items()] for t in trials
    }
    try:
        sweeper.validate_batch_is_legal(list(overrides.values()))
    except Exception:
        for t in trials:
            study.tell(t, state=TrialState.FAIL)
        raise
    error: Exception | None = None
    for run in _runs(trials):
        results = sweeper.launcher.launch(
            [overrides[t.number] for t in run], initial_job_idx=run[0].number
        )
        returns.append(results)
        for t, ret in zip(run, results, strict=True):
            try:
                values = _values(ret, n_obj)
            except Exception as e:  # the job raised, or returned no objective
                study.tell(t, state=TrialState.FAIL)
                error = error or e
                continue
            if not all(math.isfinite(v) for v in values):
                log.warning("trial %d returned %s: FAIL (a rerun replaces it)", t.number, values)
                study.tell(t, state=TrialState.FAIL)
                continue
            study.tell(t, values)
            log.info("trial %d: %s -> %s", t.number, t.params, values)
    return error
