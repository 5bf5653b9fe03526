"""``train``: fit a refiner on the frozen predictor, then evaluate it (docs/design.md §2).

``run(cfg)`` composes data -> predictor -> refiner -> LightningModule -> Trainer explicitly and
writes ``<run dir>/metrics.json`` (its keys and format version: :mod:`prediflow.report.schema`).

The final evaluation runs on ``eval.device`` (default ``auto``: the trainer's accelerator), not
where Lightning leaves the model after ``fit`` (the CPU); ``config.device`` records it.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig

from prediflow.evaluation import choose_shrink, evaluate_split, time_pipeline
from prediflow.lit.checkpoints import load_model_file, save_model_file
from prediflow.lit.distributed import (
    RankSeed,
    accelerator_defaults,
    check_launch,
    leave_process_group,
    process_rank,
)
from prediflow.lit.heartbeat import ProgressLog
from prediflow.lit.plateau import plateau_from_config
from prediflow.lit.refiner_module import RefinerModule
from prediflow.lit.resume import EpochCheckpoint, SafeCheckpointIO
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.pipeline import Deployment, PrediFlow
from prediflow.report.summary import format_duration
from prediflow.report.wandb_run import log_run_results
from prediflow.tasks.build import (
    build_refiner_net,
    check_run_config,
    config_hash,
    dims_of,
    plain,
)
from prediflow.tasks.common import (
    apply_threads,
    auto_resume,
    build_callbacks,
    build_loggers,
    close_loggers,
    config_choice,
    eval_device,
    paper_recipe_warning,
    reseed,
    training_device,
    write_json,
)
from prediflow.tasks.pretrain import obtain_predictor, stage_convergence

log = logging.getLogger(__name__)


def setup_data(cfg: DictConfig) -> Any:
    """Instantiate and set up the datamodule of ``cfg.data``."""
    dm = instantiate(cfg.data)
    dm.prepare_data()
    dm.setup()
    return dm


def _progress_hook(split: str) -> dict[str, Any]:
    """``on_batch=`` heartbeat for :func:`evaluate_split` (issue #20)."""
    return {"on_batch": ProgressLog(f"eval {split}")}


def evaluate_model(
    cfg: DictConfig, model: PrediFlow, dm: Any, n: int, m: int, agg: str
) -> dict[str, Any]:
    """Evaluate on val and test, tune the shrinkage baseline on val, time the pipeline.

    The model is moved to ``eval.device`` first (:func:`~prediflow.tasks.common.eval_device`:
    default the trainer's accelerator), so a GPU run evaluates on the GPU.

    With ``eval.knn`` (default true; model files saved before the key lack it) the
    nearest-neighbour reference is fitted once on the train split (windows every
    ``eval.knn_stride`` frames) and scored on every split as ``baselines.knn`` (K = n samples,
    with ``k`` and ``stride``) and ``baselines.knn_mean``.
    """
    from prediflow.knn import DEFAULT_STRIDE, move_reference, reference_from_datamodule

    ev = cfg.eval
    device = eval_device(cfg)
    model.to(device)
    links = dm.robot_links
    knn = None
    if bool(ev.get("knn", True)):
        stride = int(ev.get("knn_stride", DEFAULT_STRIDE))
        start = time.perf_counter()
        knn = reference_from_datamodule(dm, stride)
        knn = move_reference(knn, device)
        log.info("kNN reference fitted in %s", format_duration(time.perf_counter() - start))
    kwargs = dict(
        n=n,
        m=m,
        agg=agg,
        horizons=tuple(ev.horizons),
        penetration_radius=float(ev.penetration_radius),
        robot_links=links,
        knn=knn,
        seed=int(cfg.seed),
        batch_size=int(ev.get("batch_size", 8)),
    )
    results: dict[str, Any] = {}
    raw = {}
    lam = None
    # val first: it chooses the shrinkage factor λ, and the other splits score that λ only
    # (the baseline reports no other; the λ grid is most of the metric time).
    for split in sorted(ev.splits, key=lambda s: s != "val"):
        grid = tuple(ev.shrink_grid) if split == "val" else (() if lam is None else (lam,))
        n_windows = len(dm.eval_dataset(split))
        log.info("evaluating %s: %d windows, N=%d, M=%d, on %s", split, n_windows, n, m, device)
        start = time.perf_counter()
        progress = {"progress": sys.stdout.isatty(), **_progress_hook(split)}
        raw[split] = evaluate_split(model, dm, split, **kwargs, shrink_grid=grid, **progress)
        log.info("evaluated %s in %s", split, format_duration(time.perf_counter() - start))
        if split == "val" and ev.shrink_grid:
            lam = choose_shrink(raw["val"])
    main = "model" if model.refiner is not None else "predictor"
    for split, res in raw.items():
        results[split] = res[main]
    baselines: dict[str, Any] = {}
    for split, res in raw.items():
        baselines.setdefault("predictor", {})[split] = res["predictor"]
        baselines.setdefault("sample_mean", {})[split] = res["sample_mean"]
        baselines.setdefault("last_frame", {})[split] = res["last_frame"]
        if lam is not None:
            baselines.setdefault("shrink", {})[split] = dict(
                res[f"shrink@{lam:g}"], shrink_factor=lam
            )
        if knn is not None:
            baselines.setdefault("knn", {})[split] = dict(res["knn"], k=n, stride=knn.stride)
            baselines.setdefault("knn_mean", {})[split] = dict(res["knn_mean"], k=n)
    # Flatten the test baselines to the schema of docs/report.md (the val ones stay nested).
    # test metrics at the top level (as the model's), val and any other split (e.g. "all" of a
    # cross-data evaluation) under their names
    results["baselines"] = {
        k: dict(
            v.get("test", {}),
            val=v.get("val"),
            **{s: r for s, r in v.items() if s not in ("test", "val")},
        )
        for k, v in baselines.items()
    }
    ds = dm.eval_dataset("test" if "test" in ev.splits else ev.splits[0])
    first = ds[0]
    human = first["human"][None, : dm.spec.t_obs]
    robot = first["robot"][None, : dm.spec.t_obs] if "robot" in first else None
    results["timing"] = time_pipeline(
        model,
        human,
        robot,
        n=n,
        m=m,
        agg=agg,
        n_warmup=int(ev.timing_warmup),
        n_runs=int(ev.timing_runs),
    )
    return results


def run(cfg: DictConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Train and evaluate one refiner configuration.

    Under DDP (``trainer=ddp``) only global rank 0 saves the model file, evaluates and writes
    ``metrics.json``; the other ranks return ``({"rank": r}, objects)`` after ``fit``
    (:mod:`prediflow.lit.distributed`).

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
    robot_cond = bool(cfg.robot_cond) and cfg.refiner.name != "none"
    if robot_cond and not dm.has_robot:
        raise ValueError(f"robot_cond=true but data={cfg.data.name} has no robot/partner stream")
    dims = dims_of(dm)
    predictor = FrozenPredictor(obtain_predictor(cfg, dm))
    # Training the predictor here (cold cache) or loading it must leave the same random state.
    reseed(int(cfg.seed), dm)
    refiner = build_refiner_net(cfg.refiner, dims, robot_cond)
    model = PrediFlow(
        predictor,
        refiner,
        dims["t_obs"],
        dims["t_pred"],
        dims["n_coeffs"],
        robot_cond,
        deploy=Deployment.from_config(plain(cfg.get("deploy"))),
    )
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
        loggers = build_loggers(cfg)
        module = RefinerModule(
            model,
            lr=float(cfg.optim.lr),
            weight_decay=float(cfg.optim.weight_decay),
            warmup_frac=float(cfg.optim.warmup_frac),
            ema_decay=cfg.optim.ema_decay,
            ema_warmup=float(cfg.optim.get("ema_warmup", 10.0)),
            alpha_batches=int(cfg.optim.alpha_batches),
            alpha_scale=float(cfg.optim.get("alpha_scale", 1.0)),
            val_n=int(cfg.eval.val_n),
            val_m=int(cfg.eval.val_m),
            agg=str(cfg.agg),
            fps=dm.fps,
            horizons=tuple(cfg.eval.horizons),
            hparams=plain(cfg),
        )
        epoch_ckpt = EpochCheckpoint(ckpt_dir, fingerprint)
        trainer = instantiate(
            cfg.trainer,
            **accelerator_defaults(cfg.trainer),
            logger=loggers or False,
            callbacks=[
                *build_callbacks(cfg),
                *plateau_callbacks(cfg),
                epoch_ckpt,
                RankSeed(int(cfg.seed)),
            ],
            plugins=[SafeCheckpointIO()],
        )
        check_launch(trainer)
        ckpt_path = cfg.get("ckpt_path") or auto_resume(cfg, ckpt_dir, fingerprint)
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
            out_dir / "checkpoints" / "prediflow.pt",
            "pipeline",
            plain(cfg),
            dm.signature(),
            dims,
            predictor,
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
        from prediflow.report.curves import REFINER_METRIC, run_convergence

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


def training_fingerprint(cfg: dict[str, Any]) -> str:
    """Hash of the resolved config entries a refiner run's training depends on."""
    return config_hash({k: v for k, v in cfg.items() if k not in _NOT_TRAINING})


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


def run_summary(cfg: DictConfig) -> dict[str, Any]:
    """The config facts the report needs."""
    rnet = cfg.refiner.get("net") or {}
    return {
        "refiner": cfg.refiner.name,
        "robot_cond": bool(cfg.robot_cond) and cfg.refiner.name != "none",
        "agg": str(cfg.agg),
        "predictor": cfg.predictor.name,
        "data": cfg.data.name,
        "seed": int(cfg.seed),
        "n": int(cfg.eval.n),
        "m": int(cfg.eval.m),
        "n_steps": int(rnet.get("n_steps", 1)) if rnet else None,
        "param": str(rnet.get("param", "velocity")) if rnet and "n_steps" in rnet else None,
        "grid_frac": float(rnet.get("grid_frac", 0.0)) if rnet and "n_steps" in rnet else None,
        "device": device_label(eval_device(cfg)),
    }


def device_label(device: torch.device) -> str:
    """``cpu`` or ``cuda:<index>`` (the current GPU for a bare ``cuda``): where tensors went."""
    if device.type == "cuda" and device.index is None:
        return f"cuda:{torch.cuda.current_device()}"
    return str(device)
