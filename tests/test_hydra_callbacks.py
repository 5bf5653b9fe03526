"""The Optuna pieces of the hparams_search sweeps: the hang-free multi-objective TPE sampler and
the callback that makes a stored study resumable (n_trials = the study's total)."""

from __future__ import annotations

import multiprocessing as mp
import warnings
from pathlib import Path

import optuna
import pytest
from omegaconf import OmegaConf

from prediflow.tasks.hydra_callbacks import MultiObjectiveTPESampler, ResumeOptunaStudy

optuna.logging.set_verbosity(optuna.logging.ERROR)


def _two_objectives(trial: optuna.Trial) -> tuple[float, float]:
    return trial.suggest_float("x", 0.0, 1.0), 0.01 * trial.suggest_int("d", 1, 4)


def _optimize(sampler_cls: type, n_startup: int, multivariate: bool, q: mp.Queue) -> None:
    warnings.simplefilter("ignore")
    sampler = sampler_cls(seed=0, n_startup_trials=n_startup, multivariate=multivariate)
    study = optuna.create_study(directions=["minimize", "minimize"], sampler=sampler)
    study.optimize(_two_objectives, n_trials=5)
    q.put(len([t for t in study.trials if t.state.name == "COMPLETE"]))


def _finishes(
    sampler_cls: type, n_startup: int, multivariate: bool = False, timeout: float = 60.0
) -> bool:
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_optimize, args=(sampler_cls, n_startup, multivariate, q))
    p.start()
    p.join(timeout)
    if p.is_alive():
        p.kill()
        p.join()
        return False
    return q.get(timeout=5) == 5


@pytest.mark.parametrize("multivariate", [False, True])
@pytest.mark.parametrize("n_startup", [0, 1, 3])
def test_multi_objective_tpe_does_not_hang(n_startup: int, multivariate: bool) -> None:
    assert _finishes(MultiObjectiveTPESampler, n_startup, multivariate)


def test_stock_tpe_still_hangs_on_optuna_2() -> None:
    """optuna#3670: if this starts passing (optuna >= 3.0.2), the guard can go."""
    if tuple(int(v) for v in optuna.__version__.split(".")[:2]) >= (3, 0):
        pytest.skip("fixed upstream")
    assert not _finishes(optuna.samplers.TPESampler, 1, timeout=8.0)


def _cfg(tmp_path: Path, n_trials: int) -> OmegaConf:
    return OmegaConf.create(
        {
            "optimized_metric": ["a/x", "b/y"],
            "hydra": {
                "sweep": {"dir": str(tmp_path / "sweep")},
                "sweeper": {
                    "storage": f"sqlite:///{tmp_path / 'optuna.db'}",
                    "study_name": "s",
                    "direction": ["minimize", "minimize"],
                    "n_trials": n_trials,
                    "sampler": {"seed": 7},
                },
            },
        }
    )


def test_resume_counts_completed_trials_and_requeues_interrupted(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, 5)
    storage = cfg.hydra.sweeper.storage
    study = optuna.create_study(study_name="s", storage=storage, directions=["minimize"] * 2)
    for v in (1.0, 2.0):
        t = study.ask()
        t.suggest_float("x", 0.0, 5.0)
        study.tell(t, [v, 3.0 - v])
    left_running = study.ask()
    x = left_running.suggest_float("x", 0.0, 5.0)
    OmegaConf.set_readonly(cfg.hydra, True)  # as Hydra hands it over

    ResumeOptunaStudy().on_multirun_start(cfg)

    assert cfg.hydra.sweeper.n_trials == 3  # 5 in total, 2 done
    assert cfg.hydra.sweeper.sampler.seed == 7 + 4  # 3 stored trials + the re-queued one
    study = optuna.load_study(study_name="s", storage=storage)
    states = [t.state.name for t in study.trials]
    assert states == ["COMPLETE", "COMPLETE", "FAIL", "WAITING"]
    assert study.ask().suggest_float("x", 0.0, 5.0) == x  # the interrupted trial runs next

    ResumeOptunaStudy().on_multirun_end(cfg)
    res = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    assert res.objectives == ["a/x", "b/y"] and res.n_complete == 2
    assert sorted(s.number for s in res.solutions) == [0, 1]  # both on the Pareto front


def test_resume_with_study_complete_runs_nothing(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, 1)
    study = optuna.create_study(
        study_name="s", storage=cfg.hydra.sweeper.storage, directions=["minimize"] * 2
    )
    t = study.ask()
    study.tell(t, [1.0, 1.0])
    ResumeOptunaStudy().on_multirun_start(cfg)
    assert cfg.hydra.sweeper.n_trials == 0
    assert (tmp_path / "sweep").is_dir()  # the sweeper writes its results there
