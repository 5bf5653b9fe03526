"""``RefinerModule``: train one refiner on top of a frozen predictor (Algorithm 1)."""

from __future__ import annotations

import copy
import logging
from collections import deque
from typing import Any

import lightning as L
import torch
from torch import Tensor, nn

from prediflow.metrics.accumulator import MotionMetrics
from prediflow.optim import (
    batchnorm_layers,
    ema_decay_at,
    ema_update,
    reestimate_batchnorm,
    warmup_cosine_optimizer,
)
from prediflow.pipeline import PrediFlow
from prediflow.residuals import coarse_draft, window_features

log = logging.getLogger(__name__)


class RefinerModule(L.LightningModule):
    """Frozen predictor + trainable refiner.

    Each training window gets one fresh coarse prediction (under no-grad) and the refiner's loss
    on its residual. α (the residual scale) is estimated by the task before ``fit``
    (:func:`~prediflow.residuals.estimate_refiner_alpha`, then :meth:`set_alpha`) and stored in
    the refiner's state (so in every checkpoint); ``fit`` refuses a refiner without it.

    Args:
        model: the pipeline (its predictor must be wrapped in ``FrozenPredictor``).
        lr, weight_decay, warmup_frac: AdamW and the warm-up + cosine schedule.
        ema_decay: EMA of the refiner weights used for validation/test (``None``: off).
        ema_warmup: EMA warm-up constant (:func:`~prediflow.optim.ema_decay_at`; 0: off).
        bn_batches: an EMA refiner with BatchNorm (the GCN) gets its running statistics
            re-estimated for the EMA weights on the last this many training batches before each
            validation (:func:`~prediflow.optim.reestimate_batchnorm`), so validation, the best
            checkpoint and the exported model use statistics of the weights they hold. 0: off
            (the statistics copied from the live model).
        val_n, val_m, agg: sampling for the per-epoch validation metrics.
        fps, horizons: for horizon errors in validation.
        hparams: the resolved run config, saved into checkpoints.
    """

    def __init__(
        self,
        model: PrediFlow,
        lr: float = 2.5e-4,
        weight_decay: float = 0.0,
        warmup_frac: float = 0.1,
        ema_decay: float | None = None,
        ema_warmup: float = 10.0,
        bn_batches: int = 16,
        val_n: int = 10,
        val_m: int = 2,
        agg: str = "mean",
        fps: float = 60.0,
        horizons: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0),
        hparams: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        if model.refiner is None:
            raise ValueError("RefinerModule needs a refiner (refiner=none has nothing to train)")
        self.model = model
        self.lr, self.weight_decay, self.warmup_frac = lr, weight_decay, warmup_frac
        self.ema_decay = ema_decay
        self.ema_warmup = float(ema_warmup)
        self.val_n, self.val_m, self.agg = val_n, val_m, agg
        self.ema: nn.Module | None = copy.deepcopy(model.refiner) if ema_decay else None
        if self.ema is not None:
            self.ema.requires_grad_(False)
        if bn_batches < 0:
            raise ValueError(f"bn_batches must be >= 0, got {bn_batches}")
        # The refiner inputs of the last training batches (they do not depend on its weights);
        # None: nothing to re-estimate (no EMA, no BatchNorm, or bn_batches=0).
        self._bn_inputs: deque[tuple[Tensor, ...]] | None = None
        if bn_batches and self.ema is not None and batchnorm_layers(self.ema):
            self._bn_inputs = deque(maxlen=bn_batches)
        self.val_metrics = MotionMetrics(fps=fps, horizons_s=tuple(horizons))
        self.save_hyperparameters({"cfg": hparams or {}}, ignore=["model"])

    def eval_model(self) -> PrediFlow:
        """The pipeline with the EMA refiner if EMA is on (used for validation, test, export)."""
        if self.ema is None:
            return self.model
        return PrediFlow(
            self.model.predictor,
            self.ema,
            self.model.t_obs,
            self.model.t_pred,
            self.model.n_dct,
            self.model.robot_cond,
        )

    def set_alpha(self, value: float) -> None:
        """Set the refiner's α (:func:`~prediflow.residuals.estimate_refiner_alpha`) and copy
        the refiner into its EMA, which starts from the α-scaled weights."""
        self.model.refiner.set_alpha(value)
        if self.ema is not None:
            self.ema.load_state_dict(self.model.refiner.state_dict())

    def on_fit_start(self) -> None:
        alpha = getattr(self.model.refiner, "alpha", None)
        if alpha is not None and torch.isnan(alpha).any():
            raise ValueError(
                "the refiner's alpha is not set: estimate it before fit "
                "(prediflow.residuals.estimate_refiner_alpha, then RefinerModule.set_alpha)"
            )

    # ------------------------------------------------------------------ training
    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        f = window_features(self.model, batch)
        draft = coarse_draft(self.model, f["cond_h"])  # (B, L, 3J)
        loss = self.model.refiner.loss(f["y"], draft, f["cond_h"], f["cond_r"])
        if self._bn_inputs is not None:
            self._bn_inputs.append((f["y"], draft, f["cond_h"], f["cond_r"]))
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"non-finite training loss {loss.item()} at step {self.global_step}"
            )
        self.log(
            "train/loss",
            loss,
            prog_bar=True,
            on_step=True,
            on_epoch=True,
            batch_size=f["y"].shape[0],
            sync_dist=True,  # DDP: the global batch's loss, not rank 0's share
        )
        return loss

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        if self.ema is not None:
            decay = ema_decay_at(self.global_step, self.ema_decay, self.ema_warmup)
            ema_update(self.ema, self.model.refiner, decay)

    def configure_optimizers(self) -> dict[str, Any]:
        params = [p for p in self.model.refiner.parameters() if p.requires_grad]
        return warmup_cosine_optimizer(
            params,
            self.lr,
            self.weight_decay,
            self.warmup_frac,
            self.trainer.estimated_stepping_batches,
        )

    def on_validation_epoch_start(self) -> None:
        if self.ema is not None and self._bn_inputs:
            ema = self.ema
            reestimate_batchnorm(ema, lambda x: ema.loss(*x), self._bn_inputs)

    def validation_step(self, batch: dict[str, Tensor], batch_idx: int) -> None:
        model = self.eval_model()
        human = batch["human"]
        J = human.shape[2]
        robot, t_obs = batch.get("robot"), model.t_obs
        obs_r = None if robot is None else robot[:, :t_obs]
        _, y = model.sample_dct(human[:, :t_obs], obs_r, self.val_n, self.val_m, self.agg)
        pred = model.decode_future(y, J)  # (B, S, T_p, J, 3)
        self.val_metrics.update(pred, human[:, model.t_obs :])

    def on_validation_epoch_end(self) -> None:
        values = self.val_metrics.compute()  # already reduced over DDP ranks (sum/count)
        self.val_metrics.reset()
        # sync_dist averages equal values across ranks: a no-op that keeps Lightning quiet.
        for key in ("ade_best", "ade_median", "ade_worst", "fde_best", "fde_median", "fde_worst"):
            if key in values:
                self.log(f"val/{key}", values[key], prog_bar=key == "ade_median", sync_dist=True)
        if "ade_best" in values:
            self.log("val/ade", values["ade_best"], sync_dist=True)
