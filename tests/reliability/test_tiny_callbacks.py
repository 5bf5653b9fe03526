"""``experiment=tiny callbacks=default``: the default callbacks must work with the tiny run.

``conf/experiment/tiny.yaml`` disables Lightning's progress bar (quiet CI logs); Lightning then
refuses any progress-bar callback, so tiny drops the default callbacks' ``progress`` entry
(``callbacks.progress: null``, skipped by ``build_callbacks``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import lightning.pytorch as pl
import pytest
from hydra.utils import instantiate
from lightning.pytorch.callbacks import ProgressBar

from prediflow.report.schema import read_metrics
from prediflow.tasks.common import build_callbacks
from tests.conftest import compose_cfg

REPO = Path(__file__).resolve().parents[2]


def test_tiny_default_callbacks_compose_without_progress_bar(tmp_path: Path) -> None:
    """The composed config has no progress bar callback and the Trainer accepts the list."""
    cfg = compose_cfg(
        "train", ["experiment=tiny", "callbacks=default", f"paths.output_dir={tmp_path}"]
    )
    assert cfg.trainer.enable_progress_bar is False
    assert cfg.callbacks.progress is None
    callbacks = build_callbacks(cfg)
    assert not any(isinstance(c, ProgressBar) for c in callbacks)
    trainer = instantiate(cfg.trainer, logger=False, callbacks=callbacks)
    assert isinstance(trainer, pl.Trainer)
    assert trainer.progress_bar_callback is None


def test_tiny_none_callbacks_still_empty(tmp_path: Path) -> None:
    """With tiny's own ``callbacks: none`` the null entry builds no callback."""
    cfg = compose_cfg("train", ["experiment=tiny", f"paths.output_dir={tmp_path}"])
    assert build_callbacks(cfg) == []


# 8-35 s here depending on load; the compose test above covers the fix in the fast suite.
@pytest.mark.slow
def test_train_tiny_with_default_callbacks_runs(tmp_path: Path) -> None:
    """``python train.py experiment=tiny callbacks=default`` exits 0 and writes metrics.json."""
    run_dir, cache = tmp_path / "run", tmp_path / "cache"
    env = {**os.environ, "PREDIFLOW_CACHE": str(cache)}
    proc = subprocess.run(
        [
            sys.executable,
            "train.py",
            "experiment=tiny",
            "callbacks=default",
            f"hydra.run.dir={run_dir}",
            f"paths.cache_dir={cache}",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    metrics = run_dir / "metrics.json"
    assert metrics.is_file(), proc.stderr[-4000:]
    assert "config" in read_metrics(metrics)
