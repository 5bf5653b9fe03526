"""``train``: fit a refiner on the frozen predictor, then evaluate it (docs/design.md §2).

``run(cfg)`` composes data -> predictor -> refiner -> LightningModule -> Trainer explicitly and
writes ``<run dir>/metrics.json`` (its keys and format version: :mod:`prediflow.report.schema`).

The final evaluation runs on ``eval.device`` (default ``auto``: the trainer's accelerator), not
where Lightning leaves the model after ``fit`` (the CPU); ``config.device`` records it.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig
from torch import nn
from torch.utils.data import DataLoader

from prediflow.lit.distributed import (
    RankSeed,
    accelerator_defaults,
    check_launch,
    leave_process_group,
    process_rank,
)
from prediflow.lit.plateau import plateau_from_config
from prediflow.lit.refiner_module import RefinerModule
from prediflow.lit.resume import EpochCheckpoint, SafeCheckpointIO
from prediflow.modelfile import check_data_signature, load_model_file, save_model_file
from prediflow.models.build import build_refiner_net, dims_of, plain, robot_conditioned
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.pipeline import Deployment, PrediFlow
from prediflow.report.curves import REFINER_METRIC, run_convergence
from prediflow.report.wandb_run import log_run_results
from prediflow.residuals import estimate_refiner_alpha
from prediflow.tasks.common import (
    apply_threads,
    auto_resume,
    build_callbacks,
    build_loggers,
    check_run_config,
    close_loggers,
    config_choice,
    config_hash,
    paper_recipe_warning,
    reseed,
    setup_data,
    training_device,
    val_interval,
    write_json,
)
from prediflow.tasks.pretrain import obtain_predictor
from prediflow.tasks.scoring import evaluate_model, run_summary
from prediflow.tasks.store import stage_convergence, without_null_seeds

log = logging.getLogger(__name__)


def check_data(cfg: DictConfig, dm: Any) -> None:
    """Refuse, before any training, a robot-conditioned refiner on data without the robot."""
    if robot_conditioned(cfg) and not dm.has_robot:
        raise ValueError(f"robot_cond=true but data={cfg.data.name} has no robot/partner stream")


def build_predictor(cfg: DictConfig, dm: Any) -> FrozenPredictor:
    """The run's frozen predictor (``cfg.predictor``: a model file, or ``auto``)."""
    predictor = FrozenPredictor(obtain_predictor(cfg, dm))
    # Training the predictor here (cold cache) or loading it must leave the same random state.
    reseed(int(cfg.seed), dm)
    return predictor


def build_pipeline(cfg: DictConfig, dm: Any, predictor: FrozenPredictor) -> PrediFlow:
    """The pipeline: ``predictor`` + the refiner of ``cfg.refiner``, with ``cfg.deploy``."""
    robot_cond = robot_conditioned(cfg)
    dims = dims_of(dm)
    refiner = build_refiner_net(cfg.refiner, dims, robot_cond)
    return PrediFlow(
        predictor,
        refiner,
        dims.t_obs,
        dims.t_pred,
        dims.n_dct,
        robot_cond,
        deploy=Deployment.from_config(plain(cfg.get("deploy"))),
    )


def init_refiner_from(refiner: nn.Module, path: str | Path, signature: str) -> list[str]:
    """Start ``refiner`` from the refiner weights of a pipeline model file (a warm start).

    For a refiner that extends another one's network, e.g. ``refiner=meanflow`` from a
    ``refiner=flow`` run: the keys the file lacks (MeanFlow's interval embedding) keep their
    initialisation and are returned (and logged); α comes with the weights when the file has
    one. A resumed run reads its own checkpoint after this, so resumption is unchanged.

    Raises:
        ValueError: the file is not a pipeline model file with a refiner, was trained on other
            data, or holds keys this refiner does not have or of other shapes.
    """
    blob = load_model_file(path)
    state = blob.get("refiner")
    if blob.get("kind") != "pipeline" or not state:
        raise ValueError(f"init_refiner={path}: not a pipeline model file with a refiner")
    check_data_signature(blob, signature, path)
    state = refiner.warm_start_state(state)
    own = refiner.state_dict()
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(k for k in state if k in own and own[k].shape != state[k].shape)
    if unexpected or shapes:
        raise ValueError(
            f"init_refiner={path} does not fit this refiner: keys it does not have "
            f"{unexpected[:5]}, keys of other shapes {shapes[:5]}"
        )
    missing = sorted(set(own) - set(state))
    refiner.load_state_dict(state, strict=False)
    log.info(
        "refiner initialised from %s (%d tensors; %d kept their init: %s)",
        path,
        len(state),
        len(missing),
        ", ".join(missing[:4]) + (" ..." if len(missing) > 4 else ""),
    )
    return missing


def build_module(cfg: DictConfig, model: PrediFlow, dm: Any) -> RefinerModule:
    """The LightningModule that trains ``model.refiner`` (``cfg.optim``, ``cfg.eval``)."""
    return RefinerModule(
        model,
        lr=float(cfg.optim.lr),
        weight_decay=float(cfg.optim.weight_decay),
        warmup_frac=float(cfg.optim.warmup_frac),
        ema_decay=cfg.optim.ema_decay,
        ema_warmup=float(cfg.optim.get("ema_warmup", 10.0)),
        bn_batches=int(cfg.optim.get("bn_batches", 16)),
        val_n=int(cfg.eval.val_n),
        val_m=int(cfg.eval.val_m),
        agg=str(cfg.agg),
        fps=dm.fps,
        horizons=tuple(cfg.eval.horizons),
        hparams=plain(cfg),
    )


def fit_alpha(
    cfg: DictConfig, module: RefinerModule, dm: Any, device: Any, loggers: list[Any]
) -> None:
    """Estimate the refiner's α before ``fit`` on the first ``optim.alpha_batches`` batches.

    The batches are the epoch-0 training windows in order, unshuffled, on ``device`` (the
    trainer's); a refiner without α, or with one already set, is left alone.
    """
    alpha = getattr(module.model.refiner, "alpha", None)
    if alpha is None or not torch.isnan(alpha).any():
        return
    loader = DataLoader(dm.train_dataset(epoch=0), batch_size=dm.batch_size)
    n, scale = int(cfg.optim.alpha_batches), float(cfg.optim.get("alpha_scale", 1.0))
    value = estimate_refiner_alpha(module.model, loader, n, scale, device)
    module.set_alpha(value)
    log.info("alpha = %.4f (residual std %.4f m)", value, 1.0 / value)
    for lg in loggers:
        lg.log_metrics({"alpha": value}, step=0)


def build_trainer(
    cfg: DictConfig, loggers: list[Any], ckpt_dir: Path, fingerprint: str
) -> L.Trainer:
    """The trainer of ``cfg.trainer`` with the run's callbacks and safe checkpoint I/O."""
    trainer = instantiate(
        cfg.trainer,
        **accelerator_defaults(cfg.trainer),
        **val_interval(cfg.trainer, int(cfg.trainer.get("max_epochs") or 0)),
        logger=loggers or False,
        callbacks=[
            *build_callbacks(cfg),
            *plateau_callbacks(cfg),
            EpochCheckpoint(ckpt_dir, fingerprint),
            RankSeed(int(cfg.seed)),
        ],
        plugins=[SafeCheckpointIO()],
    )
    check_launch(trainer)
    return trainer


def run(cfg: DictConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Train and evaluate one refiner configuration.

    The config is read in the order of composition: data, predictor, refiner (the pipeline),
    LightningModule, trainer. Under DDP (``trainer=ddp``) only global rank 0 saves the model
    file, evaluates and writes ``metrics.json``; the other ranks return
    ``({"rank": r}, objects)`` after ``fit`` (:mod:`prediflow.lit.distributed`).

    Returns:
        ``(metrics, objects)``: the content of ``metrics.json`` and the built objects.
    """
    check_run_config(cfg)
    apply_threads(cfg)
    trainer_cfg = cfg.get("trainer") or {}
    warning = paper_recipe_warning(
        config_choice("size"), training_device(trainer_cfg.get("accelerator")), cfg
    )
    if warning is not None:
        log.warning(warning)
    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    start = time.perf_counter()
    dm = setup_data(cfg)
    check_data(cfg, dm)
    model = build_pipeline(cfg, dm, build_predictor(cfg, dm))
    refiner = model.refiner
    objects: dict[str, Any] = {"datamodule": dm, "model": model}
    loggers: list[Any] = []
    eval_model = model
    ckpt_dir = out_dir / "checkpoints"
    fingerprint = training_fingerprint(plain(cfg))
    finished = finished_model(ckpt_dir / "prediflow.pt", fingerprint, dm.signature())
    if refiner is not None and finished is not None:
        # Killed after training, during the final evaluation: evaluate, do not retrain.
        log.info("%s holds this run's trained model: evaluating it", ckpt_dir / "prediflow.pt")
        refiner.load_state_dict(finished["refiner"])
    elif refiner is not None:
        if cfg.get("init_refiner"):  # before the module copies the refiner into its EMA
            init_refiner_from(refiner, cfg.init_refiner, dm.signature())
        loggers = build_loggers(cfg)
        module = build_module(cfg, model, dm)
        trainer = build_trainer(cfg, loggers, ckpt_dir, fingerprint)
        ckpt_path = cfg.get("ckpt_path") or auto_resume(cfg, ckpt_dir, fingerprint)
        if ckpt_path is None:  # a resumed fit restores α with the weights
            fit_alpha(cfg, module, dm, trainer.strategy.root_device, loggers)
        trainer.fit(module, datamodule=dm, ckpt_path=ckpt_path, weights_only=True)
        objects.update(module=module, trainer=trainer)
        if trainer.interrupted:
            close_loggers(loggers)
            raise KeyboardInterrupt(
                "training interrupted; resume with ckpt_path=<run>/checkpoints/last.ckpt"
            )
        # DDP: every rank leaves the process group, then rank 0 alone writes and evaluates.
        leave_process_group()
        if not trainer.is_global_zero:
            close_loggers(loggers)
            return {"rank": trainer.global_rank}, objects
        eval_model = module.eval_model()
        save_model_file(
            ckpt_dir / "prediflow.pt",
            "pipeline",
            plain(cfg),
            dm.signature(),
            dims_of(dm),
            model.predictor,
            eval_model.refiner,
        )
    if "trainer" not in objects and process_rank() != 0:
        # A rank started by SLURM or torchrun with no fit to join: rank 0 evaluates.
        return {"rank": process_rank()}, objects
    if cfg.get("trainer", {}).get("fast_dev_run"):
        metrics = {"config": run_summary(cfg), "fast_dev_run": True}
        write_json(out_dir / "metrics.json", metrics)
        close_loggers(loggers)
        return metrics, objects
    metrics = evaluate_model(cfg, eval_model, dm, int(cfg.eval.n), int(cfg.eval.m), str(cfg.agg))
    metrics["config"] = run_summary(cfg)
    metrics["wall_s"] = time.perf_counter() - start
    alpha = getattr(eval_model.refiner, "alpha", None)
    if alpha is not None:
        metrics["alpha"] = float(alpha)
    if refiner is not None:  # the refiner's val curve (a refiner=none run trains nothing here)
        metrics["convergence"] = run_convergence(out_dir, REFINER_METRIC)
    # The frozen predictor's own stages (teacher, student), where this cache trained them.
    metrics["convergence_stages"] = stage_convergence(cfg.predictor, cfg, dm)
    write_json(out_dir / "metrics.json", metrics)
    for lg in loggers:
        lg.log_metrics({f"test/{k}": v for k, v in metrics["test"].items()})
    m, agg, seed = int(cfg.eval.m), str(cfg.agg), int(cfg.seed)
    log_run_results(loggers, metrics, eval_model, dm, out_dir, m=m, agg=agg, seed=seed)
    close_loggers(loggers)
    log.info("metrics written to %s", out_dir / "metrics.json")
    return metrics, objects


def plateau_callbacks(cfg: DictConfig) -> list[Any]:
    """The refiner's plateau stop (``cfg.plateau_stop``), as a list of zero or one callback."""
    stop = plateau_from_config(plain(cfg.get("plateau_stop")))
    return [] if stop is None else [stop]


# Config entries that do not change what a refiner run trains: where it writes, what it logs,
# how it is evaluated and how it was started.
_NOT_TRAINING = ("ckpt_path", "resume", "paths", "logger", "callbacks", "eval", "task_name")


# Entries added after runs were made: at null they are left out of the hash, so those runs keep
# their fingerprints (and resume or re-evaluate instead of retraining).
_NEUTRAL_WHEN_NULL = ("init_refiner",)


def training_fingerprint(cfg: dict[str, Any]) -> str:
    """Hash of the resolved config entries a refiner run's training depends on.

    ``seed: null`` entries at any depth (``predictor.seed``) and the top-level entries of
    ``_NEUTRAL_WHEN_NULL`` at null are not hashed: the runs made before they existed keep
    their fingerprints.
    """
    kept = {
        k: v
        for k, v in cfg.items()
        if k not in _NOT_TRAINING and not (k in _NEUTRAL_WHEN_NULL and v is None)
    }
    return config_hash(without_null_seeds(kept))


def finished_model(path: Path, fingerprint: str, signature: str) -> dict[str, Any] | None:
    """The model file at ``path`` if it is complete and of this configuration and data."""
    if not path.is_file():
        return None
    try:
        blob = load_model_file(path)
    except ValueError as err:  # a torn or foreign file: train again, keep nothing of it
        log.warning("ignoring %s: %s", path, err)
        return None
    same = training_fingerprint(blob["config"]) == fingerprint
    return blob if same and blob["data_signature"] == signature else None
