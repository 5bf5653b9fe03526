"""Pieces shared by the train, pretrain and evaluate tasks."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig

log = logging.getLogger(__name__)


def build_loggers(cfg: DictConfig) -> list[Any]:
    """Instantiate every logger of ``cfg.logger`` (CSV, W&B offline, ...)."""
    lcfg = cfg.get("logger") or {}
    return [instantiate(v) for v in lcfg.values() if v is not None and "_target_" in v]


def build_callbacks(cfg: DictConfig) -> list[Any]:
    """Instantiate every callback of ``cfg.callbacks``."""
    ccfg = cfg.get("callbacks") or {}
    return [instantiate(v) for v in ccfg.values() if v is not None and "_target_" in v]


def apply_threads(cfg: DictConfig) -> None:
    """Set torch's intra-op thread count from ``cfg.threads`` (``None``: leave torch's default)."""
    import torch

    threads = cfg.get("threads")
    if threads is None:
        return
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive integer or null, got {threads!r}")
    torch.set_num_threads(threads)


def auto_resume(cfg: DictConfig, ckpt_dir: Path, fingerprint: str, what: str = "") -> Path | None:
    """With ``resume=auto`` (the default), the ``last.ckpt`` a killed fit of this config left.

    ``what`` names the fit in the log line ("resuming <what> from <path>").
    """
    from prediflow.lit.resume import resume_path

    if str(cfg.get("resume", "auto")) != "auto":
        return None
    path = resume_path(ckpt_dir, fingerprint)
    if path is not None:
        log.info("resuming %sfrom %s", f"{what} " if what else "", path)
    return path


def reseed(seed: int, dm: Any | None = None) -> None:
    """Seed every global generator and the data module's augmentation generator.

    Called at each point after which a run must not depend on what came before (e.g. whether
    its predictor was trained in this process or read from the cache).
    """
    import lightning as L

    L.seed_everything(seed, workers=True, verbose=False)
    if dm is not None and hasattr(dm, "reseed"):
        dm.reseed()


def close_loggers(loggers: list[Any]) -> None:
    """Finish W&B runs so the next job of a multirun (same process) starts a fresh one."""
    for lg in loggers:
        experiment = getattr(lg, "_experiment", None)
        if experiment is not None and hasattr(experiment, "finish"):
            experiment.finish()


def write_json(path: str | Path, obj: dict[str, Any]) -> Path:
    """Write JSON atomically, with NaN/inf turned into null (strict JSON for other tools)."""

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(clean(obj), indent=1, sort_keys=True))
    tmp.replace(path)
    return path
