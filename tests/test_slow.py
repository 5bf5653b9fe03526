"""End-to-end subprocess checks of the commands users run (``-m slow``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    env = dict(
        os.environ, WANDB_MODE="offline", PREDIFLOW_CACHE=str(tmp / "cache"), OMP_NUM_THREADS="2"
    )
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
    assert len([t for t in study.trials if t.state.name == "COMPLETE"]) == 2
    # Rerunning the same command continues the stored study instead of starting over.
    _run(args[:-1] + [f"hydra.sweep.dir={tmp_path / 'sweep2'}"], tmp_path)
    study = optuna.load_study(study_name="prediflow_alpha_depth", storage=storage)
    assert len([t for t in study.trials if t.state.name == "COMPLETE"]) == 4


@pytest.mark.slow
def test_wandb_offline_run_is_written(tmp_path) -> None:
    run_dir = tmp_path / "run"
    _run(["train.py", "experiment=tiny", "logger=default", f"hydra.run.dir={run_dir}"], tmp_path)
    assert list((run_dir / "wandb").glob("offline-run-*")), "no offline W&B run directory"
    assert (run_dir / "metrics.json").is_file()
