"""Faults from outside the process: ``kill -9`` mid-run and mid-sweep, two cold runs at once.

Each test runs the real ``train.py`` in subprocesses (``-m slow``).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from prediflow.report.schema import read_metrics
from tests.helpers import entry_env

ROOT = Path(__file__).resolve().parents[2]
LAST = Path("checkpoints") / "last.ckpt"
TINY = ["experiment=tiny", "trainer.max_epochs=6", "data.samples_per_epoch=320"]


def start(args: list[str], cache: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "train.py", *args],
        cwd=ROOT,
        env=entry_env(cache),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finish(proc: subprocess.Popen, timeout: float = 900) -> str:
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out[-4000:]
    return out


def kill_when(proc: subprocess.Popen, ready, timeout: float = 600) -> None:  # noqa: ANN001
    """SIGKILL ``proc`` as soon as ``ready()`` holds (or fail if it ends or times out first)."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, "the run ended before the kill point"
        assert time.monotonic() < deadline, "kill point never reached"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def saved_epoch(run: Path) -> int | None:
    try:
        return int(torch.load(run / LAST, weights_only=True)["epoch"])
    except Exception:  # not there yet, or being replaced
        return None


@pytest.mark.slow
def test_kill_9_mid_training_loses_at_most_one_epoch(tmp_path) -> None:
    cache = tmp_path / "cache"
    reference = tmp_path / "ref"
    finish(start([*TINY, f"hydra.run.dir={reference}"], cache))
    cut = tmp_path / "cut"
    proc = start([*TINY, f"hydra.run.dir={cut}"], cache)
    kill_when(proc, lambda: (saved_epoch(cut) or 0) >= 1)
    epoch = saved_epoch(cut)
    assert epoch is not None and not (cut / "metrics.json").exists()
    out = finish(start([*TINY, f"hydra.run.dir={cut}"], cache))
    if epoch < 5:  # killed before the last epoch ended: the fit resumes after `epoch`
        assert "resuming from" in out
    assert not list(cut.rglob("*.tmp")), "a killed write left a temp file"
    ref = read_metrics(reference / "metrics.json")
    got = read_metrics(cut / "metrics.json")
    assert got["test"] == ref["test"] and got["val"] == ref["val"]


@pytest.mark.slow
def test_two_cold_runs_at_once_both_finish_and_train_the_predictor_once(tmp_path) -> None:
    cache = tmp_path / "cache"
    runs = [tmp_path / "a", tmp_path / "b"]
    procs = [start(["experiment=tiny", f"hydra.run.dir={r}"], cache) for r in runs]
    outs = [finish(p) for p in procs]
    trained = sum(o.count("no cached swiftdiff predictor") for o in outs)
    assert trained == 1, "the predictor was trained more than once"
    metrics = [read_metrics(r / "metrics.json") for r in runs]
    assert metrics[0]["test"] == metrics[1]["test"]


@pytest.mark.slow
def test_killed_sweep_resumes_without_redoing_finished_jobs(tmp_path) -> None:
    cache = tmp_path / "cache"
    sweep = tmp_path / "sweep"
    args = ["-m", "refiner=det,flow", *TINY, f"hydra.sweep.dir={sweep}"]

    def first_done() -> bool:
        return any(p.parent.name.startswith("0_") for p in sweep.glob("*/metrics.json"))

    proc = start(args, cache)
    kill_when(proc, first_done)
    (job0,) = sweep.glob("0_*")
    before = read_metrics(job0 / "metrics.json")
    stamp = (job0 / LAST).stat().st_mtime_ns
    out = finish(start(args, cache))
    assert "holds this run's trained model" in out  # job 0 is evaluated, not trained again
    assert (job0 / LAST).stat().st_mtime_ns == stamp
    assert read_metrics(job0 / "metrics.json")["test"] == before["test"]
    (job1,) = sweep.glob("1_*")
    assert (job1 / "metrics.json").is_file()


@pytest.mark.slow
def test_kill_9_mid_predictor_training_resumes_the_stage(tmp_path) -> None:
    """A cold-cache predictor training (pretrain.py) killed after an epoch picks up there."""
    args = [
        "predictor=transfusion",
        "experiment=tiny",
        "recipe.transfusion.epochs=6",
        "data.samples_per_epoch=320",
    ]

    def pretrain(run: Path, cache: Path) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "pretrain.py", *args, f"hydra.run.dir={run}"],
            cwd=ROOT,
            env=entry_env(cache),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )

    reference = tmp_path / "ref"
    finish(pretrain(reference, tmp_path / "cache_ref"))
    cut = tmp_path / "cut"
    proc = pretrain(cut, tmp_path / "cache_cut")
    kill_when(proc, lambda: (saved_epoch(cut) or 0) >= 1)
    epoch = saved_epoch(cut)
    out = finish(pretrain(cut, tmp_path / "cache_cut"))
    if epoch is not None and epoch < 5:
        assert "resuming predictor training from" in out
    ref = read_metrics(reference / "metrics.json")
    got = read_metrics(cut / "metrics.json")
    assert got["test"] == ref["test"]
