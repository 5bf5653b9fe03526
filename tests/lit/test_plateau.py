"""PlateauStop: training stops once the val curve is flat; the best epoch's weights are kept."""

from __future__ import annotations

import runpy
from pathlib import Path

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, TensorDataset

from prediflow.lit.plateau import PlateauStop, plateau_from_config
from prediflow.metrics.convergence import plateau_verdict, replay_plateau_stop, stop_decision
from prediflow.tasks.common import val_interval

# Val metric per epoch: falls for 5 epochs, reaches 0.5 at epoch 5, then stays flat (noisy above).
CURVE = [1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.52, 0.51, 0.53, 0.5, 0.52, 0.51] + [0.52] * 30


class Scripted(L.LightningModule):
    """Logs ``val/metric`` = CURVE[epoch]; a buffer remembers the epoch its weights are from."""

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.register_buffer("epoch_of_weights", torch.tensor(-1))

    def training_step(self, batch: list[torch.Tensor], batch_idx: int) -> torch.Tensor:
        self.epoch_of_weights.fill_(self.current_epoch)
        return (self.w - 1.0).pow(2).sum()

    def validation_step(self, batch: list[torch.Tensor], batch_idx: int) -> None:
        self.log("val/metric", CURVE[self.current_epoch])

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.SGD(self.parameters(), lr=0.01)


def loader() -> DataLoader:
    return DataLoader(TensorDataset(torch.zeros(2, 1)), batch_size=1)


def fit(
    tmp_path, stop: PlateauStop, max_epochs: int = 40, **trainer_kwargs: int
) -> tuple[L.Trainer, Scripted]:
    module = Scripted()
    trainer = L.Trainer(
        max_epochs=max_epochs,
        **trainer_kwargs,
        callbacks=[stop],
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        default_root_dir=str(tmp_path),
    )
    trainer.fit(module, loader(), loader())
    return trainer, module


def test_stops_at_the_plateau_and_restores_the_best_epoch(tmp_path) -> None:
    stop = PlateauStop(monitor="val/metric", window_frac=0.25, tol=0.01, min_frac=0.0)
    trainer, module = fit(tmp_path, stop)
    # 2 steps an epoch: at epoch e the window is the last quarter of 2(e+1) steps; the best
    # (epoch 5, step 12) is before it from epoch 7 on (w0 = 0.75 * 16 = 12).
    assert trainer.current_epoch == 8  # stopped after epoch 7's validation
    assert stop.stopped_step == 16
    assert stop.best_step == 12 and stop.best_value == pytest.approx(0.5)
    assert int(module.epoch_of_weights) == 5  # the weights of the best epoch, not the last
    assert stop.summary()["restored_best"]


def test_validating_every_second_epoch_decides_on_those_epochs(tmp_path) -> None:
    # The CPU recipe validates every 2nd epoch; the stop and the best weights come from epochs
    # 1, 3, 5, ... (0-based) only: CURVE's best, epoch 5, is one of them.
    stop = PlateauStop(monitor="val/metric", window_frac=0.25, tol=0.01, min_frac=0.0)
    kwargs = {"check_val_every_n_epoch": 2, **val_interval({"check_val_every_n_epoch": 2}, 40)}
    trainer, module = fit(tmp_path, stop, **kwargs)
    assert stop.steps[:4] == [4, 8, 12, 16]  # 2 steps an epoch, val after epochs 1, 3, 5, 7
    # Points (4, .9) (8, .7) (12, .5) (16, .51): at step 16 the best of the last quarter
    # (steps > 12) is 0.51, not 1 % below the 0.5 before it: plateau, as with every epoch.
    assert len(stop.steps) == 4 and stop.stopped_step == 16
    assert stop.best_step == 12 and int(module.epoch_of_weights) == 5


@pytest.mark.parametrize(
    ("k", "max_epochs", "expected"),
    [
        (2, 120, {}),
        (2, 64, {}),
        (1, 7, {}),
        (None, 7, {}),
        (2, 1, {"check_val_every_n_epoch": 1}),
        (4, 10, {"check_val_every_n_epoch": 1}),
    ],
)
def test_val_interval_keeps_the_last_epoch_validated(k, max_epochs, expected) -> None:
    assert val_interval({"check_val_every_n_epoch": k}, max_epochs) == expected


@pytest.mark.parametrize("k", [0, -2, 1.5, True, "2"])
def test_val_interval_rejects_a_bad_k(k) -> None:
    with pytest.raises(ValueError, match="check_val_every_n_epoch"):
        val_interval({"check_val_every_n_epoch": k}, 10)


def test_min_frac_delays_the_stop(tmp_path) -> None:
    stop = PlateauStop(monitor="val/metric", min_frac=0.5)  # 40 epochs * 2 steps: not before 40
    trainer, _ = fit(tmp_path, stop)
    assert stop.stopped_step == 40
    assert trainer.current_epoch == 20


def test_keep_best_off_keeps_the_last_weights(tmp_path) -> None:
    stop = PlateauStop(monitor="val/metric", min_frac=0.0, keep_best=False)
    _, module = fit(tmp_path, stop)
    assert int(module.epoch_of_weights) == 7


def test_a_curve_that_keeps_falling_runs_to_the_end(tmp_path) -> None:
    CURVE_BACKUP = list(CURVE)
    CURVE[:] = [1.0 / (1 + e) for e in range(len(CURVE))]  # >1 % better every epoch
    try:
        stop = PlateauStop(monitor="val/metric", min_frac=0.0)
        trainer, _ = fit(tmp_path, stop, max_epochs=12)
    finally:
        CURVE[:] = CURVE_BACKUP
    assert stop.stopped_step is None
    assert trainer.current_epoch == 12


def test_state_round_trip_decides_the_same() -> None:
    stop = PlateauStop(monitor="val/metric")
    stop.steps, stop.values = [2, 4], [1.0, 0.9]
    stop.best_value, stop.best_step, stop.best_state = 0.9, 4, {"w": torch.ones(1)}
    again = PlateauStop(monitor="val/metric")
    again.load_state_dict(stop.state_dict())
    assert again.steps == [2, 4] and again.values == [1.0, 0.9]
    assert again.best_step == 4 and torch.equal(again.best_state["w"], torch.ones(1))


def test_a_missing_metric_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(KeyError, match="val/nothing"):
        fit(tmp_path, PlateauStop(monitor="val/nothing"))


def test_config() -> None:
    assert plateau_from_config(None) is None
    stop = plateau_from_config({"monitor": "val/x", "tol": 0.02})
    assert stop.monitor == "val/x" and stop.tol == 0.02
    with pytest.raises(ValueError, match="patience"):
        plateau_from_config({"patience": 3})
    with pytest.raises(ValueError, match="window_frac"):
        PlateauStop(window_frac=1.5)


@pytest.mark.parametrize("every", [1, 2])
def test_the_replay_decides_as_the_callback_did(tmp_path, every) -> None:
    # The callback, fitted for real, and the replay of its logged curve agree on the stop and
    # on the weights kept, at both validation intervals.
    stop = PlateauStop(monitor="val/metric", window_frac=0.25, tol=0.01, min_frac=0.0)
    fit(tmp_path, stop, check_val_every_n_epoch=every)
    steps = [2 * (e + 1) for e in range(len(CURVE))]
    got = replay_plateau_stop(steps, CURVE, every, 0.25, 0.01, min_steps=0)
    assert got["stopped_step"] == stop.stopped_step == 16
    assert got["best_step"] == stop.best_step and got["best"] == pytest.approx(stop.best_value)


def test_the_replay_reports_a_curve_that_never_flattens() -> None:
    falling = [1.0 / (i + 1) for i in range(12)]
    got = replay_plateau_stop(list(range(1, 13)), falling, every=3)
    assert got["stopped_step"] is None and got["n_points"] == 4
    assert got["best_step"] == 12 and got["best"] == pytest.approx(1 / 12)
    with pytest.raises(ValueError, match="every"):
        replay_plateau_stop([1, 2], [1.0, 1.0], every=0)


def test_replay_script_reads_a_csv_log(tmp_path, capsys) -> None:
    # Lightning's CSV rows sit at global_step - 1; the script reports PlateauStop's steps.
    rows = ["epoch,step,val/metric,train/loss"]
    rows += [f"{e},{2 * (e + 1) - 1},{v}," for e, v in enumerate(CURVE[:12])]
    rows += ["11,23,,0.1"]  # a training row: no val value
    log = tmp_path / "metrics.csv"
    log.write_text("\n".join(rows) + "\n")
    script = runpy.run_path(str(Path(__file__).resolve().parents[2] / "scripts/replay_plateau.py"))
    script["main"](
        [str(log), "--monitor", "val/metric", "--planned-steps", "24", "--min-frac", "0"]
    )
    out = capsys.readouterr().out
    assert "12 evaluations of val/metric, last at step 24" in out
    assert "every 1: stopped at 16, best 0.5000 at step 12" in out
    assert "every 2: stopped at 16, best 0.5000 at step 12" in out
    with pytest.raises(ValueError, match="no column 'val/nope'"):
        script["main"]([str(log), "--monitor", "val/nope", "--planned-steps", "24"])


def test_stop_decision_is_the_verdict_above_the_floor() -> None:
    steps = list(range(100, 1100, 100))
    flat = [0.5, 0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
    stop, verdict = stop_decision(steps, flat, 0.25, 0.01, min_steps=1000, metric="m")
    assert stop and verdict == plateau_verdict(steps, flat, 0.25, 0.01, "m")
    assert not stop_decision(steps, flat, 0.25, 0.01, min_steps=1001)[0]  # below the floor
    falling = [1.0 / s for s in steps]
    assert not stop_decision(steps, falling, 0.25, 0.01, min_steps=0)[0]
