"""``evaluate``: full metrics + timing of a trained model file (``python evaluate.py ckpt=...``).

The model file (``<run>/checkpoints/prediflow.pt``) carries its resolved config, so the same data,
windows and protocol are rebuilt; ``n``, ``m``, ``agg``, ``n_steps`` and ``max_eval_windows`` may
be overridden. Writes ``<run dir>/metrics.json`` in the schema of the training runs.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import lightning as L
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from prediflow.lit.checkpoints import check_data_signature, load_model_file, load_pipeline
from prediflow.tasks.common import write_json

log = logging.getLogger(__name__)


def run(cfg: DictConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Evaluate ``cfg.ckpt``; return ``(metrics, objects)``."""
    from prediflow.tasks.train import evaluate_model, run_summary

    L.seed_everything(int(cfg.seed), workers=True)
    start = time.perf_counter()
    blob = load_model_file(cfg.ckpt)
    run_cfg = OmegaConf.create(blob["config"])
    for key in ("n", "m"):
        if cfg.get(key) is not None:
            run_cfg.eval[key] = int(cfg[key])
    if cfg.get("agg") is not None:
        run_cfg.agg = cfg.agg
    if cfg.get("max_eval_windows") is not None:
        run_cfg.data.max_eval_windows = int(cfg.max_eval_windows)
    run_cfg.eval.splits = list(cfg.splits)
    dm = instantiate(run_cfg.data)
    dm.prepare_data()
    dm.setup()
    check_data_signature(blob, dm.signature(), cfg.ckpt)
    model = load_pipeline(cfg.ckpt)
    if cfg.get("n_steps") is not None:
        if not hasattr(model.refiner, "n_steps"):
            raise ValueError("n_steps only applies to the flow refiner")
        model.refiner.n_steps = int(cfg.n_steps)
        if run_cfg.refiner.get("net"):
            run_cfg.refiner.net.n_steps = int(cfg.n_steps)
    metrics = evaluate_model(
        run_cfg, model, dm, int(run_cfg.eval.n), int(run_cfg.eval.m), str(run_cfg.agg)
    )
    metrics["config"] = run_summary(run_cfg)
    metrics["config"]["ckpt"] = str(Path(cfg.ckpt).resolve())
    metrics["wall_s"] = time.perf_counter() - start
    out = write_json(Path(cfg.paths.output_dir) / "metrics.json", metrics)
    log.info("metrics written to %s", out)
    return metrics, {"datamodule": dm, "model": model}
