"""Progress that survives redirection (issue #20): heartbeat lines, their throttle, the factory."""

from __future__ import annotations

import logging
import math

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import RichProgressBar
from torch.utils.data import DataLoader, TensorDataset

from prediflow.lit.heartbeat import (
    Heartbeat,
    ProgressLog,
    Ticker,
    eta_seconds,
    progress_bar,
    progress_line,
    shown_metrics,
    stage_name,
)
from prediflow.report.summary import format_duration
from prediflow.tasks.common import build_callbacks, stage_logging
from tests.conftest import compose_cfg


class FakeClock:
    """A clock that advances ``step`` seconds per reading."""

    def __init__(self, step: float = 1.0) -> None:
        self.t, self.step = 0.0, step

    def __call__(self) -> float:
        self.t += self.step
        return self.t


def test_durations_and_eta_are_readable() -> None:
    assert format_duration(42.4) == "42 s"
    assert format_duration(187) == "3:07"
    assert format_duration(7387) == "2:03:07"
    assert format_duration(math.nan) == "?" and format_duration(None) == "?"
    assert eta_seconds(25, 100, 10.0) == pytest.approx(30.0)
    assert math.isnan(eta_seconds(0, 100, 10.0)) and math.isnan(eta_seconds(5, math.inf, 1.0))


def test_progress_line_names_stage_count_elapsed_and_eta() -> None:
    line = progress_line("eval test", 64, 160, 62.0, "window", metrics={"loss": 0.41234})
    assert line == "eval test: window 64/160 (40.0 %), elapsed 1:02, ETA 1:33, loss 0.4123"
    unknown = progress_line("fit", 5, math.inf, 3.0, prefix="epoch 1/?")
    assert unknown == "fit: epoch 1/?, step 5, elapsed 3 s, ETA ?"


def test_ticker_fires_by_time_or_by_count() -> None:
    clock = FakeClock(1.0)
    by_time = Ticker(interval_s=2.5, clock=clock)
    assert [by_time.due() for _ in range(6)] == [False, False, True, False, False, True]
    by_count = Ticker(interval_s=None, every_n=3, clock=clock)
    assert [by_count.due() for _ in range(6)] == [False, False, True, False, False, True]
    with pytest.raises(ValueError, match="every_n_batches must be >= 1"):
        Ticker(every_n=0)


def test_progress_log_lines_for_a_loop(caplog: pytest.LogCaptureFixture) -> None:
    hook = ProgressLog("eval test", interval_s=2.5, clock=FakeClock(1.0))
    with caplog.at_level(logging.INFO, logger="prediflow.lit.heartbeat"):
        for done in range(8, 41, 8):
            hook(done, 40)
    lines = [r.getMessage() for r in caplog.records]
    assert lines and all(line.startswith("eval test: window ") for line in lines)
    assert "ETA" in lines[0] and "/40 (" in lines[0]
    assert not any("40/40" in line for line in lines)  # the caller logs the end


def test_factory_picks_the_bar_on_a_terminal_and_heartbeats_otherwise() -> None:
    assert isinstance(progress_bar(tty=True), RichProgressBar)
    beat = progress_bar(interval_s=5, tty=False)
    assert isinstance(beat, Heartbeat) and beat.ticker.interval_s == 5
    with pytest.raises(ValueError, match="set interval_s or every_n_batches"):
        Heartbeat(interval_s=None, every_n_batches=None)


def test_default_callbacks_use_the_factory_and_tiny_stays_quiet(tmp_path) -> None:
    cfg = compose_cfg("train", ["callbacks=default", f"paths.output_dir={tmp_path}"])
    assert cfg.callbacks.progress._target_ == "prediflow.lit.heartbeat.progress_bar"
    # pytest captures stdout, so it is no terminal: the heartbeat is chosen
    assert any(isinstance(c, Heartbeat) for c in build_callbacks(cfg))
    tiny = compose_cfg("train", ["experiment=tiny", "callbacks=default"])
    assert not any(isinstance(c, Heartbeat) for c in build_callbacks(tiny))


class Tiny(L.LightningModule):
    """A linear regression: the smallest module a Trainer can fit."""

    def __init__(self) -> None:
        super().__init__()
        self.net = torch.nn.Linear(2, 1)

    def training_step(self, batch, batch_idx):  # noqa: ANN001, ANN201
        x, y = batch
        loss = torch.nn.functional.mse_loss(self.net(x), y)
        self.log("train/loss", loss, on_step=True, on_epoch=True)
        return loss

    def validation_step(self, batch, batch_idx) -> None:  # noqa: ANN001
        x, y = batch
        self.log("val/loss", torch.nn.functional.mse_loss(self.net(x), y))

    def configure_optimizers(self):  # noqa: ANN201
        return torch.optim.SGD(self.parameters(), lr=0.1)


def _loader() -> DataLoader:
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(32, 2, generator=gen)
    return DataLoader(TensorDataset(x, x.sum(dim=1, keepdim=True)), batch_size=4)


def test_heartbeat_is_the_trainers_progress_bar_and_logs_stages(
    tmp_path, caplog: pytest.LogCaptureFixture
) -> None:
    beat = Heartbeat(interval_s=None, every_n_batches=3, name="toy")
    trainer = L.Trainer(
        max_epochs=2,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_model_summary=False,
        default_root_dir=tmp_path,
        callbacks=[beat],
    )
    assert trainer.progress_bar_callback is beat  # Lightning adds no tqdm bar beside it
    with caplog.at_level(logging.INFO, logger="prediflow.lit.heartbeat"):
        trainer.fit(Tiny(), train_dataloaders=_loader(), val_dataloaders=_loader())
    lines = [r.getMessage() for r in caplog.records if r.name == "prediflow.lit.heartbeat"]
    assert lines[0].startswith("toy: training started, 2 epochs, 16 steps")
    assert lines[-1].startswith("toy: training done, 2 epochs, step 16")
    steps = [line for line in lines if "step " in line and "ETA" in line]
    assert len(steps) >= 5  # 16 batches / 3, plus the last epoch's end
    assert any("train/loss" in line for line in steps)
    assert any("val/loss" in line and "(epoch end)" in line for line in steps)


def test_stage_names_and_shown_metrics() -> None:
    class Trainee(torch.nn.Module):
        stage = "vae"

    class Module:
        trainee = Trainee()

    assert stage_name(Module()) == "predictor Trainee (vae)"
    values = {"train/loss": torch.tensor(0.5), "val/loss": 2.0, "other": 1.0}
    assert shown_metrics(values) == {"train/loss": 0.5, "val/loss": 2.0}


def test_stage_logging_adds_progress_and_own_logs_once(tmp_path) -> None:
    cfg = compose_cfg("train", ["callbacks=default", "logger=csv", f"paths.output_dir={tmp_path}"])
    loggers, callbacks = stage_logging(cfg, tmp_path / "stage", None, None)
    assert [type(lg).__name__ for lg in loggers] == ["ResumableCSVLogger"]  # no W&B configured
    assert loggers[0].log_dir.startswith(str(tmp_path / "stage"))
    assert sum(isinstance(c, Heartbeat) for c in callbacks) == 1
    again, more = stage_logging(cfg, tmp_path / "stage", loggers, callbacks)
    assert again == loggers and sum(isinstance(c, Heartbeat) for c in more) == 1


def test_evaluation_gets_a_heartbeat() -> None:
    import inspect

    import prediflow.tasks.scoring as scoring
    from prediflow.evaluation import evaluate_split

    hook = scoring._progress_hook("test")["on_batch"]
    assert isinstance(hook, ProgressLog) and hook.stage == "eval test"
    assert "on_batch" in inspect.signature(evaluate_split).parameters


def test_a_long_validation_gets_progress_lines(tmp_path, caplog: pytest.LogCaptureFixture) -> None:
    """Every clock read advances 100 s, so each validation batch is "due" (this crashed once:
    ProgressBar's val-batch total needs an index only Lightning's own bars record)."""
    ticks = iter(range(0, 10**6, 100))
    beat = Heartbeat(interval_s=50.0, name="toy", clock=lambda: float(next(ticks)))
    trainer = L.Trainer(
        max_epochs=1,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        default_root_dir=tmp_path,
        callbacks=[beat],
    )
    with caplog.at_level(logging.INFO, logger="prediflow.lit.heartbeat"):
        trainer.fit(Tiny(), train_dataloaders=_loader(), val_dataloaders=_loader())
    lines = [r.getMessage() for r in caplog.records if r.name == "prediflow.lit.heartbeat"]
    val = [line for line in lines if "toy validation" in line]
    assert val and any("/8" in line for line in val)  # 8 val batches of 4
