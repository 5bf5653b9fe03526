"""Scoring shared by the train, pretrain and evaluate tasks: one schema for ``metrics.json``.

:func:`evaluate_model` scores a pipeline on the evaluation splits with its baselines and
timing; :func:`run_summary` is the ``config`` block the report reads.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Any

import torch
from omegaconf import DictConfig

from prediflow.evaluation import choose_shrink, evaluate_split, time_pipeline
from prediflow.knn import DEFAULT_STRIDE, move_reference, reference_from_datamodule
from prediflow.lit.heartbeat import ProgressLog
from prediflow.models.build import (
    diffusion_prediction,
    predictor_seed,
    predictor_width,
    robot_conditioned,
    teacher_width,
    train_mode,
)
from prediflow.pipeline import PrediFlow
from prediflow.report.summary import format_duration
from prediflow.tasks.common import eval_device

log = logging.getLogger(__name__)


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


def run_summary(cfg: DictConfig) -> dict[str, Any]:
    """The config facts the report needs."""
    rnet = cfg.refiner.get("net") or {}
    return {
        "refiner": cfg.refiner.name,
        "robot_cond": robot_conditioned(cfg),
        "agg": str(cfg.agg),
        "predictor": cfg.predictor.name,
        # distill or data, and the diffusion parameterisation (of the teacher when distilled):
        # the report names SwiftDiff's training routes and the eps / v / x0 variants apart.
        "train_mode": train_mode(cfg.predictor),
        "prediction": diffusion_prediction(cfg.predictor),
        # The networks' widths (size=cpu or size=cpu_wide): a wide run beside a narrow one is
        # another row, not a repeat of it.
        "predictor_latent": predictor_width(cfg.predictor),
        "teacher_latent": teacher_width(cfg.predictor),
        "data": cfg.data.name,
        "seed": int(cfg.seed),
        # The seed the predictor was trained from; None: a cached predictor shared by every seed.
        "predictor_seed": predictor_seed(cfg.predictor),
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
