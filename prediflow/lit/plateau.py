"""``PlateauStop``: stop training when the validation curve has flattened; keep the best weights.

The project's convergence criterion (:func:`prediflow.metrics.convergence.plateau_verdict`): a
model is at its plateau when the best validation value of the last quarter of training is less
than 1 % below the best before it. This callback applies the same verdict *during* training,
after every validation: once it says "plateau" (and at least ``min_steps`` optimiser steps have
run), training stops. So a recipe's ``max_epochs`` is an upper bound, and the run's length is
chosen by its own learning curve.

With ``keep_best`` the module's weights at the best validation value are kept (a CPU copy of the
module's state) and loaded back when training ends, so what is saved and evaluated is the best
epoch, not the last one (for modules with an EMA, the EMA is part of that state). The history
and the best weights travel in Lightning checkpoints (``state_dict``), so a resumed run decides
exactly as an uninterrupted one.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

import lightning as L
import torch

from prediflow.metrics.convergence import DEFAULT_MONITOR, stop_decision

log = logging.getLogger(__name__)


def cpu_copy(state: dict[str, Any]) -> dict[str, Any]:
    """A detached CPU copy of a state dict (tensors cloned, other values kept)."""
    return {
        k: v.detach().to("cpu", copy=True) if torch.is_tensor(v) else v for k, v in state.items()
    }


class PlateauStop(L.Callback):
    """Stop when ``monitor`` (lower is better) has reached its plateau; restore the best weights.

    Args:
        monitor: the logged validation metric, e.g. ``val/ade_median``.
        window_frac: the final fraction of training that must bring < ``tol`` improvement.
        tol: relative improvement counted as flat (0.01 = 1 %).
        min_frac: never stop before this fraction of the run's planned optimiser steps
            (``trainer.estimated_stepping_batches``): early curves are short and noisy, and a
            model that starts near the held pose may get worse before it gets better.
        keep_best: load the weights of the best validation back at the end of training.
    """

    def __init__(
        self,
        monitor: str = DEFAULT_MONITOR,
        window_frac: float = 0.25,
        tol: float = 0.01,
        min_frac: float = 0.25,
        keep_best: bool = True,
    ) -> None:
        if not 0.0 < window_frac < 1.0:
            raise ValueError(f"window_frac must be in (0, 1), got {window_frac}")
        if tol < 0 or not 0.0 <= min_frac <= 1.0:
            raise ValueError(f"tol ({tol}) must be >= 0 and min_frac ({min_frac}) in [0, 1]")
        self.monitor = monitor
        self.window_frac = float(window_frac)
        self.tol = float(tol)
        self.min_frac = float(min_frac)
        self.min_steps = 0
        self.keep_best = bool(keep_best)
        self.steps: list[int] = []
        self.values: list[float] = []
        self.best_value: float = math.inf
        self.best_step: int | None = None
        self.best_state: dict[str, Any] | None = None
        self.stopped_step: int | None = None

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.min_steps = int(self.min_frac * trainer.estimated_stepping_batches)

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        value = trainer.callback_metrics.get(self.monitor)
        if value is None:
            raise KeyError(
                f"PlateauStop monitors {self.monitor!r}, which the module did not log; "
                f"logged: {sorted(trainer.callback_metrics)}"
            )
        value = float(value)
        step = int(trainer.global_step)
        self.steps.append(step)
        self.values.append(value)
        if math.isfinite(value) and value < self.best_value:
            self.best_value, self.best_step = value, step
            if self.keep_best:
                self.best_state = cpu_copy(pl_module.state_dict())
        stop, verdict = stop_decision(
            self.steps, self.values, self.window_frac, self.tol, self.min_steps, self.monitor
        )
        # Under DDP every rank must stop at the same step (any rank's verdict stops all).
        stop = trainer.strategy.reduce_boolean_decision(stop, all=False)
        if stop and not trainer.should_stop:
            self.stopped_step = step
            trainer.should_stop = True
            log.info(
                "plateau of %s at step %d (last-%g gain %.2f%% < %g%%): stopping; best %.4f at "
                "step %s",
                self.monitor,
                step,
                self.window_frac,
                100 * verdict["rel_change"],
                100 * self.tol,
                self.best_value,
                self.best_step,
            )

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.keep_best and self.best_state is not None:
            pl_module.load_state_dict(self.best_state)
            log.info(
                "restored the weights of step %s (%s %.4f)",
                self.best_step,
                self.monitor,
                self.best_value,
            )

    def summary(self) -> dict[str, Any]:
        """What the callback decided: best value and step, where it stopped (None: ran out)."""
        return {
            "monitor": self.monitor,
            "best": None if self.best_step is None else self.best_value,
            "best_step": self.best_step,
            "stopped_step": self.stopped_step,
            "restored_best": self.keep_best and self.best_state is not None,
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps": list(self.steps),
            "values": list(self.values),
            "best_value": self.best_value,
            "best_step": self.best_step,
            "best_state": self.best_state,
            "stopped_step": self.stopped_step,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.steps = [int(s) for s in state_dict["steps"]]
        self.values = [float(v) for v in state_dict["values"]]
        self.best_value = float(state_dict["best_value"])
        self.best_step = state_dict["best_step"]
        self.best_state = state_dict["best_state"]
        self.stopped_step = state_dict["stopped_step"]


def plateau_from_config(cfg: Mapping[str, Any] | None) -> PlateauStop | None:
    """A :class:`PlateauStop` from a config mapping of its arguments (``None``: off).

    Raises:
        ValueError: on a key :class:`PlateauStop` does not take.
    """
    if cfg is None:
        return None
    known = {"monitor", "window_frac", "tol", "min_frac", "keep_best"}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise ValueError(f"plateau config: unknown keys {unknown}; known: {sorted(known)}")
    return PlateauStop(**dict(cfg))
