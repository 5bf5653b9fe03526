"""``PredictorModule``: train any predictor of the zoo (or one distillation stage).

The trainee only needs ``loss(x_full (B, T, 3J)) -> scalar``: the diffusion ε-loss of TransFusion
and HumanMAC, SwiftDiff's direct loss, a :class:`~prediflow.models.predictors.distill.Distiller`
stage, or DLow's VAE / mapping losses. An EMA copy of the weights (the anchors use 0.995) is what
gets evaluated and saved.
"""

from __future__ import annotations

import copy
from typing import Any

import lightning as L
import torch
from torch import Tensor, nn

from prediflow.inputs import flatten_poses
from prediflow.metrics.calibration import energy_score
from prediflow.metrics.displacement import per_window_metrics
from prediflow.models.predictors.base import Predictor
from prediflow.optim import ema_decay_at, ema_update, warmup_cosine_optimizer


@torch.no_grad()
def sample_metrics(
    model: Predictor, human: Tensor, n: int, generator: torch.Generator | None = None
) -> dict[str, Tensor]:
    """Validation ADEs of a predictor: best and median of ``n`` samples, and of their mean.

    Args:
        model: the predictor.
        human: (B, T_o + T_p, J, 3) full windows.
        n: samples per window.
        generator: RNG of the samples.

    Returns:
        Scalars ``ade_best``, ``ade_median``, ``ade_mean`` and ``energy_score`` (the fair
        energy score of the sample set, a strictly proper score: lowest for samples from the
        truth's own distribution), each averaged over the B windows.
    """
    obs, truth = human[:, : model.t_obs], human[:, model.t_obs :]
    samples = model.predict(obs, n, generator)  # (B, n, T_p, J, 3)
    per = per_window_metrics(samples, truth)
    mean = per_window_metrics(samples.mean(dim=1, keepdim=True), truth)["ade_best"]
    return {
        "ade_best": per["ade_best"].mean(),
        "ade_median": per["ade_median"].mean(),
        "ade_mean": mean.mean(),
        "energy_score": energy_score(samples, truth).mean(),
    }


class PredictorModule(L.LightningModule):
    """Fit ``trainee.loss`` with AdamW, warm-up + cosine and optional EMA.

    Args:
        trainee: module with ``loss(x_full)``; its trainable parameters are optimised.
        lr, weight_decay, warmup_frac: optimiser and schedule.
        ema_decay: EMA decay of ``ema_target`` (``None``: off).
        ema_warmup: EMA warm-up constant (:func:`~prediflow.optim.ema_decay_at`; 0: off).
        ema_target: the sub-module whose EMA is kept (default: ``trainee``), e.g. the student of a
            distiller.
        val_n: samples per validation window for the sample metrics (0: off). When the trained
            module is a :class:`~prediflow.models.predictors.base.Predictor`, each validation
            also logs, for the weights that get saved (the EMA), ``val/ade_best``,
            ``val/ade_median`` (of ``val_n`` samples), ``val/ade_mean`` (ADE of their mean: the
            learnt mean motion) and ``val/energy_score`` (:func:`sample_metrics`), the numbers
            the learning curves and the plateau stop read.
        hparams: resolved config saved into checkpoints.
    """

    def __init__(
        self,
        trainee: nn.Module,
        lr: float = 3e-4,
        weight_decay: float = 0.0,
        warmup_frac: float = 0.05,
        ema_decay: float | None = 0.995,
        ema_warmup: float = 10.0,
        ema_target: nn.Module | None = None,
        val_n: int = 0,
        hparams: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.trainee = trainee
        self.target = ema_target if ema_target is not None else trainee
        self.lr, self.weight_decay, self.warmup_frac = lr, weight_decay, warmup_frac
        self.ema_decay = ema_decay
        self.ema_warmup = float(ema_warmup)
        if val_n < 0:
            raise ValueError(f"val_n must be >= 0, got {val_n}")
        self.val_n = int(val_n)
        self.ema = copy.deepcopy(self.target).requires_grad_(False) if ema_decay else None
        self.save_hyperparameters({"cfg": hparams or {}}, ignore=["trainee", "ema_target"])

    def trained(self) -> nn.Module:
        """The weights to keep: the EMA copy if enabled, else the target itself."""
        return self.ema if self.ema is not None else self.target

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        loss = self.trainee.loss(flatten_poses(batch["human"]))
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite predictor loss at step {self.global_step}")
        self.log(
            "train/loss",
            loss,
            prog_bar=True,
            on_step=True,
            on_epoch=True,
            batch_size=batch["human"].shape[0],
            sync_dist=True,  # DDP: the global batch's loss, not rank 0's share
        )
        return loss

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        if self.ema is not None:
            decay = ema_decay_at(self.global_step, self.ema_decay, self.ema_warmup)
            ema_update(self.ema, self.target, decay)

    def validation_step(self, batch: dict[str, Tensor], batch_idx: int) -> None:
        gen = torch.Generator(device=self.device).manual_seed(batch_idx)
        loss = self.trainee.loss(flatten_poses(batch["human"]), generator=gen)
        # sync_dist: under DDP the logged value (and a plateau stop on it) is the mean of all
        # ranks' shares of the split, the same on every rank.
        self.log(
            "val/loss", loss, prog_bar=True, batch_size=batch["human"].shape[0], sync_dist=True
        )
        model = self.trained()
        if self.val_n and isinstance(model, Predictor):
            human = batch["human"]  # (B, T_o + T_p, J, 3)
            metrics = sample_metrics(model, human, self.val_n, gen)
            for key, value in metrics.items():
                self.log(
                    f"val/{key}",
                    value,
                    prog_bar=key == "ade_median",
                    batch_size=len(human),
                    sync_dist=True,
                )

    def configure_optimizers(self) -> dict[str, Any]:
        params = [p for p in self.trainee.parameters() if p.requires_grad]
        return warmup_cosine_optimizer(
            params,
            self.lr,
            self.weight_decay,
            self.warmup_frac,
            self.trainer.estimated_stepping_batches,
        )
