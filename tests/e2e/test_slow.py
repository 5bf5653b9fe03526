"""End-to-end subprocess checks of the commands users run (``-m slow``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import entry_env

ROOT = Path(__file__).resolve().parents[2]


def _run(args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    env = entry_env(tmp / "cache")
    proc = subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=1500
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


@pytest.mark.slow
def test_six_job_multirun_and_report(tmp_path) -> None:
    sweep = tmp_path / "sweep"
    _run(
        [
            "train.py",
            "-m",
            "refiner=flow,det,gcn",
            "robot_cond=true,false",
            "experiment=tiny",
            f"hydra.sweep.dir={sweep}",
        ],
        tmp_path,
    )
    files = sorted(sweep.rglob("metrics.json"))
    assert len(files) == 6
    seen = {
        (
            json.loads(f.read_text())["config"]["refiner"],
            json.loads(f.read_text())["config"]["robot_cond"],
        )
        for f in files
    }
    assert seen == {(r, c) for r in ("flow", "det", "gcn") for c in (True, False)}
    for f in files:
        assert (f.parent / "checkpoints" / "prediflow.pt").is_file()
        assert (f.parent / ".hydra" / "config.yaml").is_file()
        assert (f.parent / "csv" / "metrics.csv").is_file()
    out = _run(["-m", "prediflow.report", str(sweep), "--out", str(tmp_path / "report")], tmp_path)
    assert "PrediFlow" in out.stdout
    assert (tmp_path / "report" / "tables.tex").is_file()


@pytest.mark.slow
def test_optuna_sweep_smoke_and_resume(tmp_path) -> None:
    args = [
        "train.py",
        "hparams_search=alpha_depth",
        "experiment=tiny",
        "hydra.sweeper.n_trials=2",
        "hydra.sweeper.sampler.n_startup_trials=1",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]
    _run(args, tmp_path)
    import optuna

    storage = f"sqlite:///{tmp_path / 'cache' / 'optuna.db'}"
    study = optuna.load_study(study_name="prediflow_alpha_depth", storage=storage)
    first = [t.params for t in study.trials if t.state.name == "COMPLETE"]
    assert len(first) == 2
    # n_trials is the study's total: raising it by one continues the stored study with one trial.
    _run(
        [a.replace("n_trials=2", "n_trials=3") for a in args[:-1]]
        + [f"hydra.sweep.dir={tmp_path / 'sweep2'}"],
        tmp_path,
    )
    study = optuna.load_study(study_name="prediflow_alpha_depth", storage=storage)
    done = [t.params for t in study.trials if t.state.name == "COMPLETE"]
    assert len(done) == 3 and done[:2] == first
    assert (tmp_path / "sweep2" / "optimization_results.yaml").is_file()


@pytest.mark.slow
def test_wandb_offline_run_is_written(tmp_path) -> None:
    run_dir = tmp_path / "run"
    _run(["train.py", "experiment=tiny", "logger=default", f"hydra.run.dir={run_dir}"], tmp_path)
    assert list((run_dir / "wandb").glob("offline-run-*")), "no offline W&B run directory"
    assert (run_dir / "metrics.json").is_file()


@pytest.mark.slow
def test_swiftdiff_student_study_is_multi_objective_and_resumes(tmp_path) -> None:
    import optuna
    from omegaconf import OmegaConf

    def args(n_trials: int, sweep: str) -> list[str]:
        return [
            "pretrain.py",
            "hparams_search=swiftdiff_optuna",
            "experiment=tiny",
            f"hydra.sweeper.n_trials={n_trials}",
            # TPE models the study from a single trial: the case that hung optuna 2.10's
            # multi-objective TPE after the first trial (optuna#3670); Optuna >= 4 needs no patch.
            "hydra.sweeper.sampler.n_startup_trials=1",
            f"hydra.sweep.dir={tmp_path / sweep}",
        ]

    storage = f"sqlite:///{tmp_path / 'cache' / 'optuna.db'}"

    def trials() -> list:
        return optuna.load_study(study_name="swiftdiff_student", storage=storage).trials

    _run(args(3, "sweep"), tmp_path)
    first = trials()
    assert [t.state.name for t in first] == ["COMPLETE"] * 3
    assert all(len(t.values) == 2 and t.values[1] > 0 for t in first)  # (val ADE, seconds)
    results = OmegaConf.load(tmp_path / "sweep" / "optimization_results.yaml")
    assert list(results.objectives) == ["val/ade_median", "timing/predictor_s"]
    front = {s.number for s in results.solutions}  # the Pareto front
    assert front and front <= {t.number for t in first}
    assert all(len(s["values"]) == 2 for s in results.solutions)
    # n_trials is the study's total: raising it by one runs exactly one more trial and keeps
    # the completed ones.
    _run(args(4, "sweep2"), tmp_path)
    second = trials()
    assert [t.state.name for t in second] == ["COMPLETE"] * 4
    assert [(t.params, t.values) for t in second[:3]] == [(t.params, t.values) for t in first]
    assert len({t.params["predictor.train.lr"] for t in second}) == 4  # no trial redrawn
    assert OmegaConf.load(tmp_path / "sweep2" / "optimization_results.yaml").n_complete == 4
