"""An offline W&B run of a tiny in-process training holds per-epoch curves, tables and media.

One ``train`` run with ``experiment=tiny logger=default`` (CSV + W&B offline, no account, no
network), two epochs, one media window. The offline run directory is read back: the tables
and media files W&B wrote under ``files/media/``, and the run's records through
``wandb leet inspect --json`` (the metric definitions and the history rows).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

from prediflow.report.summary import metric_blocks
from prediflow.report.wandb_run import WandbRunLogger, log_run_results, results_tables
from tests.conftest import compose_cfg, tiny_overrides


@pytest.fixture(scope="module")
def wandb_run(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> tuple[Path, dict]:
    """The run folder and metrics of a 2-epoch tiny training logged to W&B offline."""
    from prediflow.tasks.train import run

    out = tmp_path_factory.mktemp("wandb_run")
    mp = pytest.MonkeyPatch()
    mp.setenv("WANDB_MODE", "offline")
    mp.setenv("WANDB_SILENT", "true")
    extra = [
        # TransFusion: one predictor stage to train in a cold cache (SwiftDiff distils in 3)
        "predictor=transfusion",
        "data.max_eval_windows=6",
        "eval.timing_runs=1",
        "logger=default",
        "trainer.max_epochs=2",
        "logger.wandb.media_windows=1",
        "logger.wandb.media_samples=2",
        "logger.wandb.media_every=30",
    ]
    try:
        metrics, _ = run(compose_cfg("train", [*tiny_overrides(out, cache_dir), *extra]))
    finally:
        mp.undo()
    return out, metrics


def _offline_run(out: Path) -> Path:
    """The run's own offline W&B run (a cold cache adds one per predictor stage trained)."""
    runs = list((out / "wandb").glob("offline-run-*"))
    assert runs
    mine = [r for r in runs if (r / "files" / "media" / "table").is_dir()]
    assert len(mine) == 1, runs
    return mine[0]


def _records(run_dir: Path) -> list[dict]:
    """The run's transaction log as JSON records (``wandb leet inspect --json``)."""
    cmd = [sys.executable, "-m", "wandb", "leet", "inspect", "--json", str(run_dir)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=True)
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def test_offline_run_has_the_results_tables(wandb_run: tuple[Path, dict]) -> None:
    out, metrics = wandb_run
    media = _offline_run(out) / "files" / "media"
    tables = {p.name.split("_")[0]: p for p in (media / "table" / "results").glob("*.table.json")}
    assert set(tables) >= {"test", "val", "horizons", "timing", "events"}
    test = json.loads(tables["test"].read_text())
    cols = test["columns"]
    for col in ("model", "ADE best (m)", "ADE median (m)", "ADE worst (m)", "FDE best (m)"):
        assert col in cols
    assert {"FDE median (m)", "FDE worst (m)", "APD (m)", "energy score (m)"} <= set(cols)
    blocks = metric_blocks(metrics, "test")
    assert [row[0] for row in test["data"]] == [label for label, _ in blocks]
    assert test["data"][0][0] == "TransFusion + PrediFlow" and len(test["data"]) >= 5
    row = dict(zip(cols, test["data"][0], strict=True))
    assert row["ADE median (m)"] == pytest.approx(metrics["test"]["ade_median"])
    assert row["APD (m)"] == pytest.approx(metrics["test"]["apd"])
    baselines = [r[0] for r in test["data"][1:]]
    assert "TransFusion alone" in baselines and "held pose (last frame)" in baselines
    horizons = json.loads(tables["horizons"].read_text())
    assert horizons["columns"][:3] == ["model", "metric", "horizon (s)"]
    assert {r[2] for r in horizons["data"]} == {0.5, 1.0, 1.5, 2.0}


def test_offline_run_has_sample_animations(wandb_run: tuple[Path, dict]) -> None:
    out, _ = wandb_run
    media = _offline_run(out) / "files" / "media"
    gifs = list((media / "videos").rglob("*.gif"))
    strips = list((media / "images").rglob("*.png"))
    assert len(gifs) == 1 and len(strips) == 1  # logger.wandb.media_windows=1
    with Image.open(gifs[0]) as gif:
        assert gif.format == "GIF" and gif.n_frames > 1
    assert gifs[0].name.startswith("test_w")
    # the same files are left in the run's viz/ folder, which the report links
    assert sorted(p.suffix for p in (out / "viz").iterdir()) == [".gif", ".png"]


def test_val_curves_are_per_epoch(wandb_run: tuple[Path, dict]) -> None:
    out, _ = wandb_run
    records = _records(_offline_run(out))
    defined = {
        r["metric"].get("name"): r["metric"].get("step_metric")
        for r in records
        if r["type"] == "metric"
    }
    for key in ("val/ade_median", "val/ade_best", "val/fde_median", "train/loss_epoch"):
        assert defined.get(key) == "epoch", (key, defined)
    history = [r["history"]["item"] for r in records if r["type"] == "history"]
    val_rows = [h for h in history if "val/ade_median" in h]
    assert [h["epoch"] for h in val_rows] == [0, 1]  # one point per epoch, epoch as x
    keys = {k.split(".")[0] for h in history for k in h}  # media are logged as nested dicts
    assert {"results/test", "results/val", "test/ade_median"} <= keys
    assert any(k.startswith("media/test_w") for k in keys)


def test_media_flag_and_runs_without_wandb(tmp_path: Path, monkeypatch) -> None:
    metrics = {
        "config": {"refiner": "none", "predictor": "swiftdiff"},
        "test": {"ade_best": 0.1, "ade_median": 0.2, "ade_worst": 0.3, "apd": 0.5},
        "timing": {"total_s": 0.01, "device": "cpu"},
    }
    assert set(results_tables(metrics)) == {"results/test", "results/timing"}
    assert log_run_results([], metrics, object(), object(), tmp_path) == {}  # logger=csv
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    logger = WandbRunLogger(save_dir=str(tmp_path), offline=True, media=False, project="t")
    try:
        # media=false: the tables only (nothing is drawn, so no model or data are needed)
        payload = log_run_results([logger], metrics, object(), object(), tmp_path)
    finally:
        logger.experiment.finish()
    assert sorted(payload) == ["results/test", "results/timing"]
    assert not (tmp_path / "viz").exists()
