"""No finished work lost: last.ckpt every epoch, bit-exact resume, resume into evaluation,
and the same metrics whether the predictor was trained in the run or read from the cache."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import lightning as L
import pytest
import torch

from prediflow.lit.resume import LAST, SafeCheckpointIO
from tests.conftest import compose_cfg, tiny_overrides


def run_train(out: Path, cache: Path, *extra: str):
    from prediflow.tasks.train import run

    return run(compose_cfg("train", [*tiny_overrides(out, cache), *extra]))


class Interrupted(RuntimeError):
    """A crash in the middle of a fit (Lightning re-raises it after its exception hooks)."""


class LastEpochProbe(L.Callback):
    """Records, at each epoch start, the epoch stored in last.ckpt; can interrupt a run."""

    def __init__(self, record: str, stop_at: int | None = None) -> None:
        self.record, self.stop_at = Path(record), stop_at

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        path = Path(trainer.default_root_dir) / "checkpoints" / LAST
        seen = json.loads(self.record.read_text()) if self.record.is_file() else []
        epoch = SafeCheckpointIO().load_checkpoint(path)["epoch"] if path.is_file() else None
        seen.append([trainer.current_epoch, epoch])
        self.record.write_text(json.dumps(seen))
        if self.stop_at is not None and trainer.current_epoch == self.stop_at:
            raise Interrupted(f"stopped at epoch {trainer.current_epoch}")


def probe(record: Path, stop_at: int | None = None) -> list[str]:
    target = f"+callbacks.probe._target_={__name__}.LastEpochProbe"
    out = [target, f"+callbacks.probe.record={record}"]
    return out + ([f"+callbacks.probe.stop_at={stop_at}"] if stop_at is not None else [])


EPOCHS = ["trainer.max_epochs=3", "data.samples_per_epoch=96"]


def test_last_ckpt_is_written_at_every_epoch_end(tmp_path, cache_dir) -> None:
    """With a best-checkpoint callback that never improves, last.ckpt still advances each epoch.

    Monitoring ``epoch`` with ``mode=min`` makes epoch 0 the best forever: Lightning's
    ``save_last`` (the old set-up) then never rewrote last.ckpt after epoch 0.
    """
    record = tmp_path / "seen.json"
    never_better = ["callbacks.checkpoint.monitor=epoch", "callbacks.checkpoint.mode=min"]
    run_train(
        tmp_path / "run", cache_dir, "callbacks=default", *never_better, *EPOCHS, *probe(record)
    )
    seen = json.loads(record.read_text())
    assert seen == [[0, None], [1, 0], [2, 1]]
    last = SafeCheckpointIO().load_checkpoint(tmp_path / "run" / "checkpoints" / LAST)
    assert last["epoch"] == 2


def test_interrupted_run_resumes_bit_exactly(tmp_path, cache_dir) -> None:
    reference, _ = run_train(tmp_path / "ref", cache_dir, *EPOCHS)
    out = tmp_path / "cut"
    with pytest.raises(Interrupted):
        run_train(out, cache_dir, *EPOCHS, *probe(tmp_path / "seen.json", stop_at=2))
    assert not (out / "metrics.json").exists()
    resumed, objects = run_train(out, cache_dir, *EPOCHS)
    # The resumed fit started at epoch 2 (one epoch redone at most), and ends where the
    # uninterrupted run ended, to the bit.
    assert objects["trainer"].current_epoch == 3
    assert resumed["test"] == reference["test"]
    assert resumed["val"] == reference["val"]
    # The learning curve keeps the rows logged before the interruption.
    assert logged_epochs(out) == logged_epochs(tmp_path / "ref") == {0, 1, 2}


def logged_epochs(run: Path) -> set[int]:
    with open(run / "csv" / "metrics.csv", newline="") as f:
        return {int(float(r["epoch"])) for r in csv.DictReader(f) if r.get("epoch")}


def test_run_killed_during_evaluation_does_not_retrain(tmp_path, cache_dir, caplog) -> None:
    first, _ = run_train(tmp_path, cache_dir, *EPOCHS)
    last = tmp_path / "checkpoints" / LAST
    stamp = last.stat().st_mtime_ns
    (tmp_path / "metrics.json").unlink()  # as if killed before the evaluation finished
    with caplog.at_level("INFO", logger="prediflow.tasks.train"):
        again, objects = run_train(tmp_path, cache_dir, *EPOCHS)
    assert "trainer" not in objects  # no fit at all
    assert last.stat().st_mtime_ns == stamp
    assert any("holds this run's trained model" in r.getMessage() for r in caplog.records)
    assert again["test"] == first["test"]


def test_same_metrics_whether_predictor_is_trained_or_cached(tmp_path) -> None:
    cache = tmp_path / "cold"
    trained, _ = run_train(tmp_path / "a", cache, "refiner=det")
    assert len(list((cache / "predictors").glob("swiftdiff-*.pt"))) == 1
    cached, _ = run_train(tmp_path / "b", cache, "refiner=det")
    assert cached["test"] == trained["test"]
    assert cached["val"] == trained["val"]


def test_model_file_as_ckpt_path_is_a_clear_error(tmp_path, cache_dir) -> None:
    run_train(tmp_path / "a", cache_dir)
    model_file = tmp_path / "a" / "checkpoints" / "prediflow.pt"
    with pytest.raises(ValueError, match="is a prediflow model file .* not a training checkpoint"):
        run_train(tmp_path / "b", cache_dir, f"ckpt_path={model_file}")


def test_checkpoint_of_another_config_is_not_resumed(tmp_path, cache_dir) -> None:
    with pytest.raises(Interrupted):
        run_train(tmp_path, cache_dir, *EPOCHS, *probe(tmp_path / "seen.json", stop_at=1))
    with pytest.raises(ValueError, match="written by a run of another configuration"):
        run_train(tmp_path, cache_dir, *EPOCHS, "optim.lr=1e-3")


def test_checkpoint_writes_leave_no_temp_files(tmp_path) -> None:
    io = SafeCheckpointIO()
    target = tmp_path / "ckpt" / "x.ckpt"
    io.save_checkpoint({"pytorch-lightning_version": "2", "w": torch.ones(2)}, target)
    assert sorted(p.name for p in target.parent.iterdir()) == ["x.ckpt"]
    assert torch.equal(io.load_checkpoint(target)["w"], torch.ones(2))

    def boom(tmp: Path) -> None:
        tmp.write_bytes(b"half a checkpoint")
        raise OSError("disk full")

    from prediflow.lit.resume import replace_atomically

    with pytest.raises(OSError, match="disk full"):
        replace_atomically(boom, target)
    assert sorted(p.name for p in target.parent.iterdir()) == ["x.ckpt"]  # old file intact
    assert torch.equal(io.load_checkpoint(target)["w"], torch.ones(2))


def test_truncated_cached_predictor_is_trained_again(tmp_path, caplog) -> None:
    cache = tmp_path / "cache"
    first, _ = run_train(tmp_path / "a", cache, "refiner=none")
    (entry,) = (cache / "predictors").glob("swiftdiff-*.pt")
    entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2])
    with caplog.at_level("WARNING", logger="prediflow.tasks.pretrain"):
        again, _ = run_train(tmp_path / "b", cache, "refiner=none")
    assert any("is unreadable" in r.getMessage() for r in caplog.records)
    assert again["test"] == first["test"]  # retrained from the same seed: the same model
    from prediflow.modelfile import load_model_file

    assert load_model_file(entry)["kind"] == "predictor"


def test_temp_files_of_killed_writers_are_swept_at_the_next_start(tmp_path) -> None:
    import subprocess
    import sys

    from prediflow.lit.resume import remove_stale_temps

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    stale = tmp_path / f".last.ckpt.{dead.stdout.strip()}.tmp"
    live = tmp_path / f".last.ckpt.{__import__('os').getpid()}.tmp"
    stale.write_bytes(b"half")
    live.write_bytes(b"in progress")
    assert remove_stale_temps(tmp_path) == [stale]
    assert not stale.exists() and live.exists()
