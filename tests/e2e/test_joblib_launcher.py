"""Hydra's joblib launcher (a dependency): sweeps run jobs in parallel, with the same results.

The fast case asks ``train.py`` for its composed config; the slow one runs a two-job tiny sweep
with the basic and the joblib launcher and compares what each job measured.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from prediflow.report.schema import read_metrics
from tests.helpers import entry_env

ROOT = Path(__file__).resolve().parents[2]
JOBLIB = ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]


def run(args: list[str], cache: Path, timeout: float = 900) -> str:
    env = entry_env(cache)
    proc = subprocess.run(
        [sys.executable, "train.py", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    return proc.stdout + proc.stderr


def test_joblib_launcher_composes_with_train(tmp_path) -> None:
    out = run([*JOBLIB, "experiment=tiny", "--cfg", "hydra"], tmp_path, timeout=120)
    launcher = yaml.safe_load(out[out.index("hydra:") :])["hydra"]["launcher"]
    assert launcher["_target_"].endswith("joblib_launcher.JoblibLauncher")
    assert launcher["n_jobs"] == 2


@pytest.mark.slow
def test_parallel_sweep_matches_the_sequential_one(tmp_path) -> None:
    cache = tmp_path / "cache"
    grid = ["-m", "refiner=det,flow", "experiment=tiny", "threads=1"]
    par = run([*grid, *JOBLIB, f"hydra.sweep.dir={tmp_path / 'par'}"], cache)
    # both jobs started with no cached predictor; one trained it, the other read it
    assert par.count("no cached swiftdiff predictor") == 1
    run([*grid, f"hydra.sweep.dir={tmp_path / 'seq'}"], cache)
    for job in ("0_*refiner=det*", "1_*refiner=flow*"):
        (a,) = (tmp_path / "par").glob(job)
        (b,) = (tmp_path / "seq").glob(job)
        got, ref = read_metrics(a / "metrics.json"), read_metrics(b / "metrics.json")
        assert got["test"] == ref["test"] and got["val"] == ref["val"]
