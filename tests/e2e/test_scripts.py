"""The diagnostics scripts run and print what their docstrings promise."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import TINY_HANDOVER, entry_env, write_handover_pickles

ROOT = Path(__file__).resolve().parents[2]
# Each runs a script in a fresh interpreter at the CPU shapes (bench) or trains two predictors
# first: minutes on 2 shared cores, so `make test-all` only.
pytestmark = pytest.mark.slow


def _script(name: str, *args: str, cache: Path | None = None) -> subprocess.CompletedProcess:
    env = entry_env(cache)
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / name), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_bench_train_measures_every_refiner_variant(tmp_path) -> None:
    out = tmp_path / "bench.json"
    args = ("--models", "refiner", "--steps", "1", "--rounds", "1", "--threads", "1")
    proc = _script("bench_train.py", *args, "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "machine:" in proc.stdout and "load average:" in proc.stdout
    rates = json.loads(out.read_text())["refiner@1"]
    assert {"base", "foreach", "no_coarse"} <= set(rates)
    assert all(math.isfinite(r) and r > 0 for r in rates.values())


def test_bench_train_times_only_the_variants_asked_for_and_names_an_unknown_one(tmp_path) -> None:
    out = tmp_path / "bench.json"
    args = ("--models", "refiner", "--steps", "1", "--rounds", "1", "--threads", "1")
    proc = _script("bench_train.py", *args, "--variants", "no_coarse", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    assert set(json.loads(out.read_text())["refiner@1"]) == {"base", "no_coarse"}
    bad = _script("bench_train.py", *args, "--variants", "no_corase")
    assert bad.returncode != 0 and "unknown --variants ['no_corase']" in bad.stderr


@pytest.fixture(scope="module")
def predictor_files(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> dict[str, Path]:
    """A tiny TransFusion and a tiny DLow model file (pretrain.py, one step each)."""
    from prediflow.tasks.pretrain import run

    files = {}
    for name in ("transfusion", "dlow"):
        tmp = tmp_path_factory.mktemp(name)
        overrides = [*tiny_overrides(tmp, cache_dir), f"predictor={name}"]
        run(compose_cfg("pretrain", [*overrides, "+trainer.fast_dev_run=true"]))
        files[name] = tmp / "checkpoints" / "predictor.pt"
    return files


def test_diffusion_x0_error_prints_every_noise_level(predictor_files, cache_dir) -> None:
    path = predictor_files["transfusion"]
    proc = _script(
        "diffusion_x0_error.py",
        str(path),
        "--data",
        "hrc_sim_tiny",
        "--windows",
        "8",
        cache=cache_dir,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "TransFusion" in lines[0] and "8 hrc_sim_tiny val windows" in lines[0]
    hold, zero = (float(x) for x in lines[1].split()[3::2])
    assert hold >= 0 and zero > 0
    rows = [line.split() for line in lines[3:]]
    assert [int(r[0]) for r in rows] == [50, 200, 500, 800, 900, 951, 981, 991]
    assert all(len(r) == 5 and all(math.isfinite(float(x)) for x in r[2:]) for r in rows)


def test_diffusion_x0_error_refuses_a_non_diffusion_predictor(predictor_files, cache_dir) -> None:
    proc = _script(
        "diffusion_x0_error.py",
        str(predictor_files["dlow"]),
        "--data",
        "hrc_sim_tiny",
        cache=cache_dir,
    )
    assert proc.returncode != 0
    assert "not a diffusion predictor" in proc.stderr


def test_handover_experiment_runs_every_step_and_resumes(tmp_path) -> None:
    """scripts/handover_experiment.sh on synthetic pickles at tiny sizes: 2 predictor-only runs
    (seed 1 with its own predictor) and 12 refiner runs, the report with the ood per-phase
    table; a rerun skips every step."""
    data = write_handover_pickles(tmp_path / "data", n_normal=10, n_variation=3)
    out = tmp_path / "out"
    env = entry_env(
        tmp_path / "cache",
        PY=sys.executable,
        OUT=str(out),
        PREDIFLOW_HANDOVER=str(data),
        OVERRIDES=" ".join(TINY_HANDOVER[1:]),  # the script names the experiment itself
    )
    script = [str(ROOT / "scripts" / "handover_experiment.sh")]
    proc = subprocess.run(script, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    runs = sorted(p.parent.relative_to(out / "sweep") for p in out.glob("sweep/**/metrics.json"))
    assert [str(r) for r in runs[:2]] == ["none/seed0", "none/seed1"] and len(runs) == 14
    metrics = json.loads((out / "sweep/seed1/gcn_robot_cond_False/metrics.json").read_text())
    assert metrics["config"]["seed"] == 1 and metrics["config"]["robot_cond"] is False
    assert metrics["config"]["predictor_seed"] == 1
    none0 = json.loads((out / "sweep/none/seed0/metrics.json").read_text())
    assert none0["config"]["predictor_seed"] is None
    cached = sorted(p.name for p in (tmp_path / "cache" / "predictors").glob("swiftdiff-*.pt"))
    assert len(cached) == 2, cached  # the shared seed-0 predictor and seed 1's own
    assert any(k.startswith("group/") for k in metrics["ood"])
    assert "Per-event-type error" in (out / "report" / "ood" / "tables.md").read_text()
    again = subprocess.run(script, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("skip ") == 4  # none0, refiners0, none1, refiners1
    missing = subprocess.run(
        script,
        cwd=ROOT,
        env={**env, "PREDIFLOW_HANDOVER": str(tmp_path / "absent")},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert missing.returncode == 2 and "handover data not found" in missing.stderr
