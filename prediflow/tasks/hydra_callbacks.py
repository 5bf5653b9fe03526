"""Hydra callbacks (``hydra.callbacks``) and the Optuna sampler of the hparams_search sweeps.

Only the sweep configs (``conf/hparams_search``) import this module, so importing Optuna here
costs the ordinary runs nothing.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import Any

import optuna
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict, read_write
from optuna.distributions import BaseDistribution
from optuna.samplers import TPESampler
from optuna.samplers._tpe.sampler import _get_observation_pairs
from optuna.study import Study
from optuna.trial import FrozenTrial, TrialState

from prediflow.tasks.sweep import objective_keys

log = logging.getLogger(__name__)


class MakeDirs(Callback):
    """Create folders before a sweep starts (e.g. the one holding the Optuna sqlite study).

    Args:
        dirs: folders to create (parents included); existing ones are left alone.
    """

    def __init__(self, dirs: list[str]) -> None:
        self.dirs = [Path(d) for d in dirs]

    def _make(self) -> None:
        for d in self.dirs:
            d.mkdir(parents=True, exist_ok=True)

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        self._make()

    def on_run_start(self, config: Any, **kwargs: Any) -> None:
        self._make()


def _directions(sweeper: DictConfig) -> list[str]:
    d = sweeper.direction
    names = list(d) if isinstance(d, ListConfig | list | tuple) else [d]
    return [getattr(x, "name", str(x)) for x in names]


def _load_study(sweeper: DictConfig) -> Study:
    return optuna.create_study(
        study_name=sweeper.study_name,
        storage=sweeper.storage,
        directions=_directions(sweeper),
        load_if_exists=True,
    )


class ResumeOptunaStudy(Callback):
    """Make ``hydra.sweeper.n_trials`` the stored study's *total*, so a rerun resumes the study.

    The Optuna sweeper (hydra-optuna-sweeper 1.2) always runs ``n_trials`` *new* trials, and a
    sweep that was interrupted leaves its trial ``RUNNING`` forever. Before the sweeper starts
    (``on_multirun_start`` runs before Hydra instantiates it) this callback:

    - marks trials left ``RUNNING`` by an interrupted sweep ``FAIL`` and queues their parameters
      again, so the interrupted trial is the next one run (do not run two sweeps of one study at
      the same time: the other sweep's running trial would look interrupted);
    - sets ``n_trials`` to ``n_trials`` minus the finished (``COMPLETE``) trials: completed
      trials are never redone, and raising ``n_trials`` by k runs exactly k more;
    - offsets ``sampler.seed`` by the number of stored trials, so the random start-up draws of a
      resumed study do not repeat those of the first run.

    After the sweep (``on_multirun_end``) it rewrites ``<sweep dir>/optimization_results.yaml``
    from the whole study (the sweeper's own file, plus the objective names and trial numbers):
    ``solutions`` is the Pareto front of a multi-objective study.
    """

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweeper = config.hydra.sweeper
        if not sweeper.get("storage"):
            return  # an in-memory study has nothing to resume
        study = _load_study(sweeper)
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            log.warning("trial %d was left running (interrupted sweep): re-queueing", t.number)
            study.tell(t.number, state=TrialState.FAIL)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # enqueue_trial is "experimental" in optuna 2
                study.enqueue_trial(dict(t.params))
        done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
        total = int(sweeper.n_trials)
        todo = max(0, total - done)
        log.info(
            "study %s: %d of %d trials complete, running %d", study.study_name, done, total, todo
        )
        # The launcher makes the sweep dir; with nothing left to run the sweeper still writes
        # optimization_results.yaml there.
        Path(config.hydra.sweep.dir).mkdir(parents=True, exist_ok=True)
        with read_write(sweeper), open_dict(sweeper):
            sweeper.n_trials = todo
            sampler = sweeper.get("sampler")
            if sampler is not None and sampler.get("seed") is not None:
                sampler.seed = int(sampler.seed) + len(study.trials)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweeper = config.hydra.sweeper
        if not sweeper.get("storage"):
            return
        study = _load_study(sweeper)
        complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if not complete:
            return
        objectives = objective_keys(config.get("optimized_metric"))
        results: dict[str, Any] = {
            "name": "optuna",
            "study_name": study.study_name,
            "storage": sweeper.storage,
            "objectives": objectives,
            "directions": _directions(sweeper),
            "n_complete": len(complete),
        }
        if len(study.directions) > 1:
            results["solutions"] = [
                {"number": t.number, "params": t.params, "values": list(t.values)}
                for t in sorted(study.best_trials, key=lambda t: t.number)
            ]
        else:
            best = study.best_trial
            results |= {"best_number": best.number, "best_params": best.params}
            results["best_value"] = best.value
        path = Path(config.hydra.sweep.dir) / "optimization_results.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(OmegaConf.create(results), path)
        log.info("study results (Pareto front for several objectives) written to %s", path)


class MultiObjectiveTPESampler(TPESampler):
    """``optuna.samplers.TPESampler`` that does not hang on multi-objective studies (optuna 2.x).

    Optuna 2.10's TPE (which supersedes the deprecated MOTPE for several objectives) never
    returns when it first models a multi-objective study from a single completed trial
    (``n_startup_trials`` <= 1; optuna#3670, fixed in optuna 3.0.2 by #3953, which
    hydra-optuna-sweeper 1.2 cannot use): ``_split_observation_pairs`` loops forever when every
    observation falls "below" (``n <= gamma(n)``), and the sweep stalls after its first trial.
    This sampler draws such trials at random instead and is TPE otherwise. Same arguments as
    ``TPESampler``: use it as ``hydra.sweeper.sampler._target_`` with the ``tpe`` sampler config.
    """

    def _stalls(self, study: Study, param_names: list[str]) -> bool:
        if not study._is_multi_objective():
            return False
        _, scores = _get_observation_pairs(
            study, param_names, self._multivariate, self._constant_liar
        )
        n = len(scores)
        return n >= self._n_startup_trials and 0 < n <= self._gamma(n)

    def _sample_relative(
        self, study: Study, trial: FrozenTrial, search_space: dict[str, BaseDistribution]
    ) -> dict[str, Any]:
        if search_space and self._stalls(study, list(search_space)):
            return {}  # every parameter then goes through sample_independent: random
        return super()._sample_relative(study, trial, search_space)

    def sample_independent(
        self,
        study: Study,
        trial: FrozenTrial,
        param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        if self._stalls(study, [param_name]):
            return self._random_sampler.sample_independent(
                study, trial, param_name, param_distribution
            )
        return super().sample_independent(study, trial, param_name, param_distribution)
