"""``pretrain``: train (or distil) a predictor of the zoo, evaluate it, and serve it frozen.

``obtain_predictor(cfg, dm)`` is what the refiner runs call: ``predictor.ckpt`` is a model file
path, or ``auto`` — reuse the cached predictor trained on the same data signature with the same
predictor config, or train it now (``<cache_dir>/predictors/<name>-<data>-<config>.pt``).

Training styles (``predictor.train.mode``):
- ``data``: the predictor's own loss on ground-truth windows (TransFusion/HumanMAC ε-loss,
  SwiftDiff's direct loss, DLow's VAE then mapping stages);
- ``distill`` (SwiftDiff): multi-step TransFusion teacher (``predictor.teacher``, itself
  ``auto``) -> one-step teacher of the same architecture -> MLP student, each matching the
  previous model's output from the same noise.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import logging
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf
from torch import Tensor, nn

from prediflow.inputs import flatten_poses
from prediflow.lit.distributed import (
    RankSeed,
    accelerator_defaults,
    check_launch,
    leave_process_group,
    process_rank,
    single_process,
    wait_for_rank_zero,
)
from prediflow.lit.heartbeat import ProgressLog
from prediflow.lit.plateau import plateau_from_config
from prediflow.lit.predictor_module import PredictorModule
from prediflow.lit.resume import EpochCheckpoint, SafeCheckpointIO
from prediflow.modelfile import save_model_file
from prediflow.models.build import (
    build_predictor_net,
    dims_of,
    plain,
    predictor_seed,
    train_mode,
)
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.models.predictors.distill import Distiller, build_target_bank
from prediflow.pipeline import PrediFlow
from prediflow.report.curves import run_convergence, stage_metric
from prediflow.report.wandb_run import log_run_results
from prediflow.tasks.common import (
    apply_threads,
    auto_resume,
    build_callbacks,
    build_loggers,
    close_loggers,
    config_hash,
    reseed,
    setup_data,
    stage_logging,
    val_interval,
    write_json,
)
from prediflow.tasks.scoring import evaluate_model, run_summary
from prediflow.tasks.store import (
    cached_stage,
    load_predictor_file,
    predictor_cache_path,
    predictor_lock,
    read_cached,
    training_dir,
    training_recipe,
)

log = logging.getLogger(__name__)


# Data-module settings a ``predictor.train`` (or stage) config may override for its own fit.
_STAGE_LOADER_KEYS = ("samples_per_epoch", "batch_size")


def _trainer(
    cfg: DictConfig,
    tcfg: dict[str, Any],
    out_dir: Path,
    loggers: list[Any] | None,
    callbacks: list[Any] | None,
    fingerprint: str,
) -> L.Trainer:
    ckpt = EpochCheckpoint(out_dir / "checkpoints", fingerprint)
    kwargs: dict[str, Any] = {
        "max_epochs": int(tcfg["max_epochs"]),
        "default_root_dir": str(out_dir),
        **val_interval(cfg.trainer, int(tcfg["max_epochs"])),
    }
    # Own CSV + W&B logs for a stage trained inside another run; progress lines (issue #20).
    loggers, callbacks = stage_logging(cfg, out_dir, loggers, callbacks)
    trainer = instantiate(
        cfg.trainer,
        **accelerator_defaults(cfg.trainer),
        **kwargs,
        logger=loggers,
        callbacks=[ckpt, RankSeed(int(cfg.seed)), *callbacks],
        plugins=[SafeCheckpointIO()],
    )
    check_launch(trainer)
    return trainer


def fit_stage(
    cfg: DictConfig,
    dm: Any,
    trainee: nn.Module,
    tcfg: dict[str, Any],
    out_dir: Path,
    ema_target: nn.Module | None = None,
    loggers: list[Any] | None = None,
    callbacks: list[Any] | None = None,
) -> nn.Module:
    """Train ``trainee.loss`` with the run's trainer config; return the (EMA) trained module.

    The stage starts from the run's seed (so it trains the same whether the stages before it
    were trained now or read from the cache) and, with ``resume=auto``, continues from
    ``<out_dir>/checkpoints/last.ckpt`` if a killed run of the same stage config left one.
    """
    reseed(int(cfg.seed), dm)
    module = PredictorModule(
        trainee,
        lr=float(tcfg["lr"]),
        weight_decay=float(tcfg.get("weight_decay", 0.0)),
        warmup_frac=float(tcfg.get("warmup_frac", 0.05)),
        ema_decay=tcfg.get("ema_decay"),
        ema_warmup=float(tcfg.get("ema_warmup", 10.0)),
        ema_target=ema_target,
        val_n=int(tcfg.get("val_n") or 0),
        hparams={"predictor_train": tcfg},
    )
    plateau = plateau_from_config(tcfg.get("plateau"))
    if plateau is not None:
        callbacks = [*(callbacks or []), plateau]
    # A stage may train on other loader settings than the run (DLow's mapping: batch 32).
    saved = {key: getattr(dm, key) for key in _STAGE_LOADER_KEYS}
    for key in _STAGE_LOADER_KEYS:
        if tcfg.get(key):
            setattr(dm, key, int(tcfg[key]))
    try:
        fingerprint = config_hash(
            {"trainee": type(trainee).__name__, "train": tcfg, "seed": int(cfg.seed)}
        )
        trainer = _trainer(cfg, tcfg, out_dir, loggers, callbacks, fingerprint)
        ckpt_path = auto_resume(cfg, out_dir / "checkpoints", fingerprint, "predictor training")
        trainer.fit(module, datamodule=dm, ckpt_path=ckpt_path, weights_only=True)
    finally:
        for key, value in saved.items():
            setattr(dm, key, value)
    if trainer.interrupted:
        raise KeyboardInterrupt(f"predictor training in {out_dir} was interrupted")
    return module.trained()


def with_predictor_seed(cfg: DictConfig, pcfg: dict[str, Any]) -> DictConfig:
    """``cfg`` with ``seed`` replaced by ``predictor.seed`` when that is set (a new config)."""
    seed = predictor_seed(pcfg)
    if seed is None or seed == int(cfg.seed):
        return cfg
    return OmegaConf.merge(cfg, {"seed": seed})


@contextlib.contextmanager
def predictor_seeded(pcfg: dict[str, Any], dm: Any) -> Iterator[None]:
    """While training a predictor with its own ``seed``: every generator and the data module's
    training windows and augmentation follow that seed; the data module's own seed is restored
    after. Without a ``predictor.seed`` nothing changes (the run's seed governs, as before).
    """
    seed = predictor_seed(pcfg)
    if seed is None:
        yield
        return
    saved = dm.seed
    dm.seed = seed
    reseed(seed, dm)
    try:
        yield
    finally:
        dm.seed = saved
        dm.reseed()


def train_predictor(
    pcfg: dict[str, Any],
    cfg: DictConfig,
    dm: Any,
    out_dir: Path,
    loggers: list[Any] | None = None,
    callbacks: list[Any] | None = None,
) -> nn.Module:
    """Train the predictor described by ``pcfg`` (a resolved ``predictor`` config).

    Every stage starts from ``pcfg["seed"]`` when it is set (the initial weights and the training
    windows too, whatever the run's seed), else from the run's seed.
    """
    with predictor_seeded(pcfg, dm):
        return _train_predictor(
            pcfg, with_predictor_seed(cfg, pcfg), dm, out_dir, loggers, callbacks
        )


def _train_predictor(
    pcfg: dict[str, Any],
    cfg: DictConfig,
    dm: Any,
    out_dir: Path,
    loggers: list[Any] | None,
    callbacks: list[Any] | None,
) -> nn.Module:
    dims = dims_of(dm)
    tcfg = pcfg["train"]
    mode = train_mode(pcfg)
    if mode == "data":
        predictor = build_predictor_net(pcfg, dims)
        stages = tcfg.get("stages")
        if not stages:
            return fit_stage(
                cfg, dm, predictor, tcfg, out_dir, loggers=loggers, callbacks=callbacks
            )
        # Multi-stage models (DLow: the VAE, then the diversity mapping on the frozen VAE).
        for stage, overrides in stages.items():
            predictor.set_stage(stage)
            stage_cfg = {k: v for k, v in tcfg.items() if k != "stages"} | dict(overrides or {})
            trained = fit_stage(
                cfg,
                dm,
                predictor,
                stage_cfg,
                out_dir / stage,
                loggers=loggers,
                callbacks=callbacks,
            )
            predictor.load_state_dict(trained.state_dict())
        return predictor
    if mode != "distill":
        raise ValueError(f"predictor.train.mode must be 'data' or 'distill', got {mode!r}")
    if "teacher" not in pcfg:
        raise ValueError("predictor.train.mode=distill needs a predictor.teacher config")
    teacher = obtain_predictor_from(pcfg["teacher"], cfg, dm)
    student = build_predictor_net(pcfg, dims)
    if not tcfg.get("two_stage", True):
        # One stage: the student's one-step x0 matches the teacher's DDIM sample directly.
        trainee = Distiller(student, FrozenPredictor(teacher), stage="one_step_teacher")
        attach_target_bank(trainee, tcfg, cfg, dm)
        trained = fit_stage(
            cfg,
            dm,
            trainee,
            tcfg,
            out_dir / "student",
            ema_target=student,
            loggers=loggers,
            callbacks=callbacks,
        )
        student.load_state_dict(trained.state_dict())
        return student
    # Stage 1: a one-step model of the teacher's architecture, initialised from the teacher.
    one_step = cached_stage(
        {"teacher": pcfg["teacher"], "stage": "one_step_teacher", "train": tcfg.get("one_step")},
        cfg,
        dm,
        lambda stage_cfg: _distil(
            stage_cfg,
            dm,
            copy.deepcopy(teacher),
            teacher,
            "one_step_teacher",
            tcfg["one_step"],
            out_dir / "one_step_teacher",
        ),
        pcfg["teacher"],
    )
    trainee = Distiller(student, FrozenPredictor(one_step), stage="student")
    attach_target_bank(trainee, tcfg, cfg, dm)
    trained = fit_stage(
        cfg,
        dm,
        trainee,
        tcfg,
        out_dir / "student",
        ema_target=student,
        loggers=loggers,
        callbacks=callbacks,
    )
    student.load_state_dict(trained.state_dict())
    return student


def augmented_windows(dm: Any, batch_size: int) -> Iterator[Tensor]:
    """Flat training windows (B, T, 3J), epoch after epoch, augmented as the training sees them."""
    for epoch in itertools.count():
        ds = dm.train_dataset(epoch)
        for lo in range(0, len(ds), batch_size):
            human = torch.stack([ds[i]["human"] for i in range(lo, min(lo + batch_size, len(ds)))])
            yield flatten_poses(dm.augment_batch({"human": human})["human"])


def attach_target_bank(trainee: nn.Module, tcfg: dict[str, Any], cfg: DictConfig, dm: Any) -> None:
    """Give a distillation stage a teacher-target bank if ``tcfg.target_bank`` (windows) is set.

    The bank is drawn from the run's seed, so a resumed stage rebuilds the same one.
    """
    size = tcfg.get("target_bank")
    if not size:
        return
    reseed(int(cfg.seed), dm)
    start = time.perf_counter()
    log.info("teacher-target bank: running the teacher on %d training windows", int(size))
    windows = augmented_windows(dm, int(tcfg.get("batch_size") or dm.batch_size))
    progress = ProgressLog("teacher-target bank")
    bank = build_target_bank(
        trainee.student, trainee.teacher, trainee.stage, windows, int(size), on_batch=progress
    )
    trainee.use_bank(bank)
    log.info("teacher-target bank: %d windows in %.1f s", len(bank), time.perf_counter() - start)


def _distil(
    cfg: DictConfig,
    dm: Any,
    student: nn.Module,
    teacher: nn.Module,
    stage: str,
    tcfg: dict[str, Any],
    out_dir: Path,
) -> nn.Module:
    student.requires_grad_(True)
    trainee = Distiller(student, FrozenPredictor(teacher), stage=stage)
    attach_target_bank(trainee, tcfg, cfg, dm)
    trained = fit_stage(cfg, dm, trainee, tcfg, out_dir, ema_target=student)
    student.load_state_dict(trained.state_dict())
    return student


def obtain_predictor_from(pcfg: dict[str, Any], cfg: DictConfig, dm: Any) -> nn.Module:
    """The predictor for ``pcfg``: from its ``ckpt`` file, or ``auto`` (cached or trained now)."""
    pcfg = plain(pcfg)
    ckpt = pcfg.get("ckpt", "auto")
    if ckpt not in (None, "auto"):
        return load_predictor_file(ckpt, dm)
    if ckpt is None:
        raise ValueError("predictor.ckpt is null: give a model file path or 'auto'")
    path = predictor_cache_path(pcfg, cfg.paths.cache_dir, dm.signature(), training_recipe(dm))
    # Under DDP the other ranks never train it: rank 0 does, once, in one process.
    if process_rank() > 0:
        return wait_for_rank_zero(
            lambda: read_cached(path, dm), lambda: predictor_lock(path), str(path)
        )
    # One process trains a missing predictor; another one started meanwhile waits, then reads it.
    with predictor_lock(path):
        cached = read_cached(path, dm)
        if cached is not None:
            return cached
        log.info(
            "no cached %s predictor for this data/config: training it (%s)", pcfg["name"], path
        )
        predictor = train_predictor(pcfg, single_process(cfg), dm, training_dir(path))
        save_model_file(
            path, "predictor", {"predictor": pcfg}, dm.signature(), dims_of(dm), predictor
        )
    return predictor


def obtain_predictor(cfg: DictConfig, dm: Any) -> nn.Module:
    """The run's predictor (``cfg.predictor``)."""
    return obtain_predictor_from(cfg.predictor, cfg, dm)


def run(cfg: DictConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Train (``mode=train``) or load (``mode=eval``) a predictor and evaluate it.

    Writes ``<run dir>/metrics.json`` (:mod:`prediflow.report.schema`, ``config.refiner="none"``)
    and ``<run dir>/checkpoints/predictor.pt``. Under DDP only rank 0 writes and evaluates; the
    other ranks return ``({"rank": r}, objects)`` (:mod:`prediflow.lit.distributed`).
    """
    apply_threads(cfg)
    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    start = time.perf_counter()
    dm = setup_data(cfg)
    dims = dims_of(dm)
    loggers: list[Any] = []
    if cfg.mode == "train":
        loggers = build_loggers(cfg)
        pcfg = plain(cfg.predictor)
        predictor = train_predictor(
            pcfg,
            cfg,
            dm,
            out_dir,
            loggers=loggers or None,
            callbacks=[c for c in build_callbacks(cfg) if not isinstance(c, ModelCheckpoint)],
        )
        # DDP: every rank leaves the process group; rank 0 alone saves and evaluates.
        rank = leave_process_group()
        if rank != 0:
            close_loggers(loggers)
            return {"rank": rank}, {"datamodule": dm}
        path = save_model_file(
            out_dir / "checkpoints" / "predictor.pt",
            "predictor",
            {"predictor": pcfg},
            dm.signature(),
            dims,
            predictor,
        )
        if pcfg.get("ckpt") == "auto":
            cache = predictor_cache_path(
                pcfg, cfg.paths.cache_dir, dm.signature(), training_recipe(dm)
            )
            if not cache.is_file():
                save_model_file(
                    cache, "predictor", {"predictor": pcfg}, dm.signature(), dims, predictor
                )
        log.info("predictor saved to %s", path)
    elif cfg.mode == "eval":
        if process_rank() != 0:  # a rank started by SLURM or torchrun: rank 0 evaluates
            return {"rank": process_rank()}, {"datamodule": dm}
        predictor = obtain_predictor(cfg, dm)
    else:
        raise ValueError(f"mode must be 'train' or 'eval', got {cfg.mode!r}")
    if cfg.get("eval_ddim_steps") is not None:
        if not hasattr(predictor, "ddim_steps"):
            raise ValueError(f"eval_ddim_steps: {cfg.predictor.name} has no DDIM sampler")
        predictor.ddim_steps = int(cfg.eval_ddim_steps)
    model = PrediFlow(
        FrozenPredictor(predictor),
        None,
        dims.t_obs,
        dims.t_pred,
        dims.n_dct,
        robot_cond=False,
    )
    cfg_eval = OmegaConf.merge(cfg, {"refiner": {"name": "none", "net": None}})
    if cfg.get("trainer", {}).get("fast_dev_run"):
        metrics = {"config": run_summary(cfg_eval), "fast_dev_run": True}
    else:
        metrics = evaluate_model(cfg_eval, model, dm, int(cfg.eval.n), 1, "mean")
        metrics["config"] = run_summary(cfg_eval)
        metrics["config"]["ddim_steps"] = getattr(predictor, "ddim_steps", None)
        metrics["wall_s"] = time.perf_counter() - start
        if cfg.mode == "train":  # on the stage's plateau monitor (else its val sample mean)
            metrics["convergence"] = run_convergence(out_dir, stage_metric(pcfg, out_dir))
    write_json(out_dir / "metrics.json", metrics)
    log_run_results(loggers, metrics, model, dm, out_dir, seed=int(cfg.seed))
    close_loggers(loggers)
    return metrics, {"datamodule": dm, "model": model}
