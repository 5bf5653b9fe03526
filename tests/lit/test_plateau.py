"""PlateauStop: training stops once the val curve is flat; the best epoch's weights are kept."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, TensorDataset

from prediflow.lit.plateau import PlateauStop, plateau_from_config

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


def fit(tmp_path, stop: PlateauStop, max_epochs: int = 40) -> tuple[L.Trainer, Scripted]:
    module = Scripted()
    trainer = L.Trainer(
        max_epochs=max_epochs,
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
