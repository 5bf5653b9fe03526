"""The ``hydra/sweeper=optuna`` plugin (hydra_plugins/prediflow_optuna_sweeper).

The sweep tests run a toy Hydra app (a float from two parameters, no model) in a subprocess, as
a user runs ``-m``, through Hydra's basic launcher; kills are real ``SIGKILL``s of that process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import optuna
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.utils import JobReturn, JobStatus
from omegaconf import OmegaConf
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.trial import TrialState

from hydra_plugins.prediflow_optuna_sweeper._search_space import as_override, distribution, split
from hydra_plugins.prediflow_optuna_sweeper._study import (
    check_space,
    make_storage,
    open_study,
    run_study,
)
from tests.conftest import compose_cfg

optuna.logging.set_verbosity(optuna.logging.ERROR)
CONF = Path(__file__).resolve().parents[2] / "conf"

APP = """
import math, time
from pathlib import Path

import hydra


@hydra.main(version_base="1.3", config_path=".", config_name="config")
def main(cfg):
    calls = Path(cfg.calls)
    calls.mkdir(exist_ok=True)
    n = len(list(calls.iterdir()))
    (calls / str(n)).write_text(f"{cfg.x} {cfg.d}")
    if n == cfg.hang_at:
        time.sleep(300)  # the test kills the sweep here
    a = (math.log10(cfg.x) - 0.3) ** 2 + 0.01 * cfg.d
    return [a, 1.0 / cfg.d] if cfg.two else a


if __name__ == "__main__":
    main()
"""

CONFIG = """
defaults:
  - override hydra/sweeper: optuna
  - override hydra/job_logging: disabled
  - _self_
x: 1.0
d: 1
two: false
seed: 0
calls: ???
hang_at: -1
hydra:
  sweep:
    subdir: ${hydra.job.num}
  sweeper:
    study_name: toy
    n_trials: 3
    sampler:
      seed: ${seed}
      n_startup_trials: 2
    params:
      x: tag(log, interval(0.1, 10.0))
      d: choice(1, 3, 5, 7)
"""


def _app(tmp: Path) -> Path:
    # A folder of its own: Hydra reads every sub-folder of the config dir as a config group.
    app = tmp / "app"
    app.mkdir(exist_ok=True)
    (app / "app.py").write_text(APP)
    if not (app / "config.yaml").exists():  # a test may have written its own first
        (app / "config.yaml").write_text(CONFIG)
    return app / "app.py"


def _own_config(tmp: Path, text: str) -> None:
    (tmp / "app").mkdir(exist_ok=True)
    (tmp / "app" / "config.yaml").write_text(text)


def _cmd(tmp: Path, storage: str, *extra: str) -> list[str]:
    return [
        sys.executable,
        str(_app(tmp)),
        "-m",
        f"calls={tmp / 'calls'}",
        f"hydra.sweeper.storage={storage}",
        f"hydra.sweep.dir={tmp / 'sweep'}",
        *extra,
    ]


def _env() -> dict[str, str]:
    return dict(os.environ, OMP_NUM_THREADS="1")


def _sweep(tmp: Path, storage: str, *extra: str) -> None:
    proc = subprocess.run(
        _cmd(tmp, storage, *extra), env=_env(), capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-3000:]


def _killed_sweep(tmp: Path, storage: str, hang_at: int, *extra: str) -> None:
    """Start a sweep, SIGKILL it while the job of call ``hang_at`` runs."""
    log = (tmp / "killed.log").open("w")
    proc = subprocess.Popen(
        _cmd(tmp, storage, f"hang_at={hang_at}", *extra), env=_env(), stdout=log, stderr=log
    )
    marker = tmp / "calls" / str(hang_at)
    deadline = time.monotonic() + 90
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.kill()
    proc.wait(timeout=30)
    log.close()
    assert marker.exists(), (tmp / "killed.log").read_text()[-3000:]


def _study(storage: str) -> optuna.Study:
    return optuna.load_study(study_name="toy", storage=make_storage(storage))


def _states(study: optuna.Study) -> list[str]:
    return [t.state.name for t in study.trials]


def _calls(tmp: Path) -> int:
    return len(list((tmp / "calls").iterdir()))


def _parse(line: str):
    return OverridesParser.create().parse_override(line)


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("a=tag(log, interval(0.1, 10.0))", FloatDistribution(0.1, 10.0, log=True)),
        ("a=interval(1e-4, 3e-3)", FloatDistribution(1e-4, 3e-3)),
        ("a=tag(int, interval(1, 64))", IntDistribution(1, 64)),
        ("a=tag(log, int, interval(1, 64))", IntDistribution(1, 64, log=True)),
        ("a=choice(1, 3, 5, 7)", CategoricalDistribution([1, 3, 5, 7])),
        ("a=flow,det,gcn", CategoricalDistribution(["flow", "det", "gcn"])),
        ("a=choice('x y', 2.5, true)", CategoricalDistribution(["x y", 2.5, True])),
        ("a=range(1, 8, 2)", IntDistribution(1, 7, step=2)),  # Hydra's range excludes 8
        ("a=tag(log, range(1, 9))", IntDistribution(1, 8, log=True)),
        ("a=range(0.5, 2.0, 0.5)", FloatDistribution(0.5, 1.5, step=0.5)),
        ("a=3", None),
        ("a=[1,2]", None),
    ],
)
def test_param_grammar_maps_to_optuna_distributions(line: str, expected) -> None:
    assert distribution(_parse(line)) == expected


@pytest.mark.parametrize(
    "line",
    [
        "a=tag(lin, interval(0, 1))",  # unknown tag
        "a=shuffle(choice(1, 2))",
        "a=choice([1, 2], [3])",  # Optuna choices are scalars
        "a=tag(log, range(1, 9, 2))",
        "a=tag(int, interval(0.5, 3))",
        "a=tag(log, choice(1, 2))",
    ],
)
def test_param_grammar_rejects_what_optuna_cannot_sample(line: str) -> None:
    with pytest.raises(ValueError, match="hydra.sweeper.params"):
        distribution(_parse(line))


def test_split_lets_the_command_line_win_and_keeps_fixed_overrides() -> None:
    params = ["x=tag(log, interval(0.1, 10.0))", "d=choice(1, 3)", "e=2"]
    argv = ["experiment=tiny", "d=5", "+f=choice(a, b)"]
    fixed, space = split(OverridesParser.create().parse_overrides(params + argv))
    assert fixed == ["d=5", "e=2", "experiment=tiny"]
    assert space == {
        "x": FloatDistribution(0.1, 10.0, log=True),
        "+f": CategoricalDistribution(["a", "b"]),
    }
    # Values go back through Hydra's grammar: a string with a comma stays one value.
    assert _parse(as_override("k", "a,b c")).value() == "a,b c"
    assert _parse(as_override("k", 1e-5)).value() == 1e-5


def test_project_studies_compose_with_this_sweeper() -> None:
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        alpha = compose("train", ["hparams_search=alpha_depth"], return_hydra_config=True)
        swift = compose("pretrain", ["hparams_search=swiftdiff_optuna"], return_hydra_config=True)
    GlobalHydra.instance().clear()
    spaces = []
    for cfg, direction in ((alpha, "minimize"), (swift, ["minimize", "minimize"])):
        sweeper = cfg.hydra.sweeper
        assert sweeper._target_.endswith("prediflow_optuna_sweeper.optuna_sweeper.OptunaSweeper")
        assert sweeper.sampler._target_ == "optuna.samplers.TPESampler"
        assert sweeper.storage.startswith("sqlite:///")
        assert OmegaConf.to_container(sweeper)["direction"] == direction
        assert sweeper.objectives == cfg.optimized_metric  # named in optimization_results
        lines = [f"{k}={v}" for k, v in sweeper.params.items()]
        fixed, space = split(OverridesParser.create().parse_overrides(lines))
        assert not fixed and len(space) == len(lines)
        spaces.append(space)
    assert spaces[0] == {
        "optim.alpha_scale": FloatDistribution(0.1, 10.0, log=True),
        "size.refiner.depth": CategoricalDistribution([1, 3, 5, 7]),
    }
    # What each study composes also builds: its sampler, and the network of one trial (the
    # smallest choice of each size; the tiny experiment's data).
    from hydra.utils import instantiate

    from prediflow.bench.latency import data_dims
    from prediflow.models.build import build_predictor_net, build_refiner_net

    assert type(instantiate(alpha.hydra.sweeper.sampler)).__name__ == "TPESampler"

    def refiner_params(depth: int) -> int:
        trial = compose_cfg("train", ["experiment=tiny", f"size.refiner.depth={depth}"])
        net = build_refiner_net(trial.refiner, data_dims(trial.data), True)
        return sum(p.numel() for p in net.parameters())

    assert refiner_params(1) < refiner_params(3)  # the swept depth reaches the network
    trial = compose_cfg(
        "pretrain", ["experiment=tiny", "size.swiftdiff.depth=1", "size.swiftdiff.latent=64"]
    )
    assert build_predictor_net(trial.predictor, data_dims(trial.data)).dim > 0


def _settings(storage: str, **kw) -> dict:
    s = dict(
        sampler=OmegaConf.create({"_target_": "optuna.samplers.RandomSampler", "seed": 7}),
        direction=["minimize", "minimize"],
        directions=None,
        storage=storage,
        study_name="s",
        n_trials=5,
        n_jobs=1,
        params=None,
        objectives=None,
    )
    return s | kw


def test_open_study_requeues_interrupted_trials_and_offsets_the_seed(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'deep' / 'optuna.db'}"  # the folder is made
    study = open_study(_settings(storage))
    for v in (1.0, 2.0):
        t = study.ask()
        t.suggest_float("x", 0.0, 5.0)
        study.tell(t, [v, 3.0 - v])
    x = study.ask().suggest_float("x", 0.0, 5.0)  # left RUNNING, as by a killed sweep

    study = open_study(_settings(storage))
    assert _states(study) == ["COMPLETE", "COMPLETE", "FAIL", "WAITING"]
    # The seed is offset by the 3 stored trials + the re-queued one: no start-up draw repeats.
    dist = FloatDistribution(0.0, 1.0)
    fresh = optuna.samplers.RandomSampler(seed=7 + 4)
    draw = study.sampler.sample_independent(study, None, "y", dist)
    assert draw == fresh.sample_independent(study, None, "y", dist)
    retry = study.ask()
    assert retry.suggest_float("x", 0.0, 5.0) == x and retry.user_attrs == {"retry_of": 2}


def test_open_study_refuses_other_directions_and_anonymous_stored_studies(tmp_path) -> None:
    storage = f"journal://{tmp_path / 'optuna.log'}"
    open_study(_settings(storage))
    with pytest.raises(ValueError, match="directions"):
        open_study(_settings(storage, direction="maximize"))
    with pytest.raises(ValueError, match="not both"):
        open_study(_settings(storage, directions=["minimize"]))
    with pytest.raises(ValueError, match="study_name"):
        open_study(_settings(storage, study_name=None))


def test_a_stored_study_keeps_its_kinds_of_distribution() -> None:
    study = optuna.create_study()
    old = {"d": CategoricalDistribution([1, 3]), "x": FloatDistribution(0.1, 1.0, log=True)}
    study.tell(study.ask(old), 1.0)
    check_space(study, old | {"x": FloatDistribution(0.5, 2.0, log=True)})  # new bounds: fine
    for new in (
        {"d": CategoricalDistribution([1, 3, 5])},  # Optuna refuses new choices
        {"x": FloatDistribution(0.1, 1.0)},
        {"d": IntDistribution(1, 3)},
    ):
        with pytest.raises(ValueError, match="study_name"):
            check_space(study, new)


def test_sqlite_study_resumes_after_a_kill(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'db' / 'optuna.db'}"
    _killed_sweep(tmp_path, storage, 1)
    study = _study(storage)
    assert _states(study) == ["COMPLETE", "RUNNING"]
    killed = study.trials[1].params

    _sweep(tmp_path, storage)  # the same command finishes the study: n_trials=3 in all
    study = _study(storage)
    assert _calls(tmp_path) == 2 + 2
    assert _states(study) == ["COMPLETE", "FAIL", "COMPLETE", "COMPLETE"]
    assert study.trials[2].params == killed and study.trials[2].user_attrs["retry_of"] == 1
    # job number = trial number: the rerun into the same sweep dir leaves the killed job's folder
    assert {p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir()} == set("0123")
    res = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    best = min((t for t in study.trials if t.state == TrialState.COMPLETE), key=lambda t: t.value)
    assert res.n_complete == 3 and res.best_number == best.number
    assert res.best_params == best.params and res.best_value == best.value


def test_multi_objective_journal_study_resumes_after_a_kill(tmp_path: Path) -> None:
    storage = f"journal://{tmp_path / 'journal' / 'optuna.log'}"
    # Multi-objective TPE modelling the study from one trial: the case that hung optuna 2.10.
    extra = [
        "two=true",
        "hydra.sweeper.direction=[minimize,minimize]",
        "hydra.sweeper.sampler.n_startup_trials=1",
        "hydra.sweeper.n_jobs=2",
        "hydra.sweeper.n_trials=4",
        "hydra.sweeper.objectives=[err,inv_d]",
    ]
    _killed_sweep(tmp_path, storage, 2, *extra)  # killed in the second batch of 2
    study = _study(storage)
    assert sorted(_states(study)) == ["COMPLETE", "COMPLETE", "RUNNING", "RUNNING"]

    _sweep(tmp_path, storage, *extra)
    study = _study(storage)
    complete = [t for t in study.trials if t.state == TrialState.COMPLETE]
    assert len(complete) == 4 and all(len(t.values) == 2 for t in complete)
    assert [t.user_attrs.get("retry_of") for t in study.trials[4:]] == [2, 3]
    res = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    assert list(res.objectives) == ["err", "inv_d"] and res.n_complete == 4
    front = {t.number for t in study.best_trials}
    assert {s.number for s in res.solutions} == front and front <= {t.number for t in complete}


class _Launcher:
    """Stands in for Hydra's launcher: runs ``task`` on each job's overrides, in this process."""

    def __init__(self, task) -> None:
        self.task, self.calls, self.launches = task, 0, []

    def launch(self, job_overrides, initial_job_idx: int) -> list[JobReturn]:
        self.launches.append((initial_job_idx, len(job_overrides)))
        rets = []
        for overrides in job_overrides:
            params = dict(o.split("=", 1) for o in overrides)
            ret = JobReturn(overrides=list(overrides), status=JobStatus.COMPLETED)
            try:
                ret.return_value = self.task(self.calls, params)
            except Exception as e:
                ret.status, ret.return_value = JobStatus.FAILED, e
            self.calls += 1
            rets.append(ret)
        return rets


def test_batches_of_n_jobs_and_failed_trials(tmp_path: Path) -> None:
    def task(n: int, params: dict) -> float:
        assert params["fixed"] == "3"
        if n == 1:
            return float("nan")  # FAIL, and the sweep goes on
        if n == 3:
            raise RuntimeError("boom")  # FAIL, and the sweep stops after this batch
        return float(params["x"])

    sweeper = SimpleNamespace(
        settings=_settings(
            f"sqlite:///{tmp_path / 'optuna.db'}",
            direction="minimize",
            n_trials=5,
            n_jobs=2,
            params={"x": "interval(0, 1)", "fixed": 3},
        ),
        config=OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path / "sweep")}}}),
        hydra_context=SimpleNamespace(config_loader=None),
        launcher=_Launcher(task),
        validate_batch_is_legal=lambda batch: None,
    )
    with pytest.raises(RuntimeError, match="boom"):
        run_study(sweeper, [])
    assert sweeper.launcher.launches == [(0, 2), (2, 2)]  # job numbers are trial numbers
    study = optuna.load_study(study_name="s", storage=f"sqlite:///{tmp_path / 'optuna.db'}")
    assert _states(study) == ["COMPLETE", "FAIL", "COMPLETE", "FAIL"]
    res = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    assert res.n_complete == 2 and res.best_value == min(study.trials[i].value for i in (0, 2))

    run_study(sweeper, [])  # the same sweep again: failed trials are replaced, 3 more
    assert sweeper.launcher.launches[2:] == [(4, 2), (6, 1)]
    sweeper.settings["n_trials"] = 7  # n_trials is the study's total: 2 more
    run_study(sweeper, [])
    assert sweeper.launcher.launches[4:] == [(7, 2)]
    run_study(sweeper, [])  # complete: launches nothing
    assert len(sweeper.launcher.launches) == 5
    study = optuna.load_study(study_name="s", storage=f"sqlite:///{tmp_path / 'optuna.db'}")
    xs = [t.params["x"] for t in study.trials]
    assert len(set(xs)) == len(xs) == 9  # each rerun re-seeds the sampler: no draw repeats
    res = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    complete = [t.value for t in study.trials if t.state == TrialState.COMPLETE]
    assert res.n_complete == len(complete) == 7 and res.best_value == min(complete)


# The toy config with the grid sampler, whose only key is its seed.
GRID_CONFIG = CONFIG.replace("      n_startup_trials: 2\n", "").replace(
    "override hydra/sweeper: optuna",
    "override hydra/sweeper: optuna\n  - override hydra/sweeper/sampler: grid",
)
GRID = [
    "x=choice(1.0, 10.0)",  # the command line's sweeps win over hydra.sweeper.params
    "d=choice(1, 3)",
    "hydra.sweeper.n_trials=4",
]


def _points(study: optuna.Study) -> list[tuple]:
    done = [t for t in study.trials if t.state == TrialState.COMPLETE]
    return sorted((t.params["x"], t.params["d"]) for t in done)


def test_grid_sampler_runs_every_point_once_and_resumes_after_a_kill(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'grid.db'}"
    _own_config(tmp_path, GRID_CONFIG)
    _killed_sweep(tmp_path, storage, 2, *GRID)
    assert _states(_study(storage)) == ["COMPLETE", "COMPLETE", "RUNNING"]
    _sweep(tmp_path, storage, *GRID)
    study = _study(storage)
    assert _points(study) == [(1.0, 1), (1.0, 3), (10.0, 1), (10.0, 3)]
    assert _states(study).count("COMPLETE") == 4 and _calls(tmp_path) == 3 + 2


def test_grid_sampler_refuses_intervals_and_more_trials_than_points(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'grid.db'}"
    _own_config(tmp_path, GRID_CONFIG)
    cmd = _cmd(tmp_path, storage, *GRID[:-1], "hydra.sweeper.n_trials=5")
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "n_trials=5 is more than the grid's 4 points" in proc.stderr
    cmd = _cmd(tmp_path, storage, "hydra.sweeper.n_trials=2")
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "params x: the grid sampler needs a choice(...)" in proc.stderr
