"""The predictor store: ``predictor.ckpt=auto`` models cached under ``<cache_dir>/predictors``.

A cached predictor is keyed by the data signature, its resolved config (without ``ckpt``) and
the data module's training recipe (:func:`predictor_cache_path`). One process trains a missing
entry under :func:`predictor_lock` while the others wait and then read it; under DDP, rank 0
trains and the other ranks wait for the file. Training itself is the caller's
(:mod:`prediflow.tasks.pretrain`): this module reads, writes and locates entries only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig
from torch import nn

from prediflow.data.cachefs import cache_lock
from prediflow.lit.distributed import process_rank, single_process, wait_for_rank_zero
from prediflow.modelfile import check_data_signature, load_model_file, save_model_file
from prediflow.models.build import build_predictor_net, dims_of, plain
from prediflow.report.curves import run_convergence, stage_metric
from prediflow.tasks.common import config_hash

log = logging.getLogger(__name__)


def predictor_lock(path: Path):  # noqa: ANN201 - a FileLock context manager
    """The lock around training-or-reading one cached predictor.

    It waits without a time limit: the holder may train for hours, and a holder that dies
    releases the lock with its process.
    """
    return cache_lock(path, timeout=-1)


def training_recipe(dm: Any) -> dict[str, Any]:
    """The data module's settings that shape a predictor's training (not its data signature).

    Windows per epoch, batch size and augmentation change what a predictor learns from the same
    data, so they belong in the ``ckpt=auto`` cache key. The seed does not: refiner runs with
    other seeds share one cached predictor.
    """
    return {
        "samples_per_epoch": int(dm.samples_per_epoch),
        "batch_size": int(dm.batch_size),
        "augment": dict(sorted(dm.augment_p.items())),
    }


def without_null_seeds(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg`` without its ``seed: None`` entries, in nested mappings too (a new dict)."""
    return {
        k: without_null_seeds(v) if isinstance(v, dict) else v
        for k, v in cfg.items()
        if not (k == "seed" and v is None)
    }


def predictor_cache_path(
    pcfg: Any, cache_dir: str | Path, signature: str, recipe: dict[str, Any] | None = None
) -> Path:
    """Where ``predictor.ckpt=auto`` keeps the predictor for this data + predictor config.

    The key hashes the resolved predictor config without ``ckpt`` and, when given, the data
    module's training recipe (:func:`training_recipe`), so any change of architecture, sizes or
    training recipe gives another file. A ``seed: null`` (at any depth, e.g. a distilled
    predictor's teacher) is left out of the key, so configs from before ``predictor.seed``
    existed keep their files; an integer ``seed`` is part of the key.
    """
    key = without_null_seeds(dict(plain(pcfg)))
    key.pop("ckpt", None)
    name = key.get("name", "predictor")
    if recipe is not None:
        key["recipe"] = recipe
    return Path(cache_dir) / "predictors" / f"{name}-{signature}-{config_hash(key)}.pt"


def training_dir(path: Path) -> Path:
    """Where the predictor cached at ``path`` trains and logs: ``.train-<key>`` beside it."""
    return path.parent / f".train-{path.stem}"


def load_predictor_file(path: str | Path, dm: Any) -> nn.Module:
    """Load a predictor (or pipeline) model file, refusing one trained on other data."""
    blob = load_model_file(path)
    check_data_signature(blob, dm.signature(), path)
    dims = dims_of(dm)
    saved = blob["dims"]
    for key in ("t_obs", "t_pred", "n_dct", "n_joints"):
        want = getattr(dims, key)
        if saved.get(key) != want:
            raise ValueError(f"checkpoint {path} has {key}={saved.get(key)}, data has {want}")
    predictor = build_predictor_net(blob["config"]["predictor"], dims)
    predictor.load_state_dict(blob["predictor"])
    return predictor


def read_cached(path: Path, dm: Any) -> nn.Module | None:
    """The cached predictor at ``path``; ``None`` (after a warning) if missing or unreadable."""
    if not path.is_file():
        return None
    try:
        predictor = load_predictor_file(path, dm)
    except ValueError as err:  # truncated or torn entry: rebuild it
        log.warning("cached predictor %s is unreadable (%s): training it again", path, err)
        path.unlink(missing_ok=True)
        return None
    log.info("reusing predictor %s", path)
    return predictor


def cached_stage(
    key_cfg: dict[str, Any],
    cfg: DictConfig,
    dm: Any,
    build: Callable[[DictConfig], nn.Module],
    arch_cfg: dict[str, Any],
) -> nn.Module:
    """Cache an intermediate model (e.g. the one-step teacher) under a ``ckpt=auto`` key.

    ``build(cfg)`` trains it when it is missing, with a one-process trainer (under DDP, rank 0
    trains it once; the other ranks wait for the file).
    """
    name = f"{arch_cfg.get('name', 'model')}_{key_cfg['stage']}"
    path = predictor_cache_path(
        {"name": name, **key_cfg}, cfg.paths.cache_dir, dm.signature(), training_recipe(dm)
    )
    dims = dims_of(dm)

    def read() -> nn.Module | None:
        if not path.is_file():
            return None
        try:
            blob = load_model_file(path)
            check_data_signature(blob, dm.signature(), path)
            # Rebuilt from the current architecture config, never from the file's.
            model = build_predictor_net(arch_cfg, dims)
            model.load_state_dict(blob["predictor"])
            return model
        except (ValueError, RuntimeError) as err:
            log.warning("cached stage %s is unusable (%s): training it again", path, err)
            path.unlink(missing_ok=True)
            return None

    if process_rank() > 0:
        return wait_for_rank_zero(read, lambda: predictor_lock(path), str(path))
    with predictor_lock(path):
        cached = read()
        if cached is not None:
            return cached
        model = build(single_process(cfg))
        save_model_file(
            path,
            "predictor",
            {"predictor": arch_cfg, "stage": key_cfg},
            dm.signature(),
            dims,
            model,
        )
    return model


def stage_dirs(pcfg: dict[str, Any], cfg: DictConfig, dm: Any) -> dict[str, Path]:
    """The training folders of an ``auto`` predictor and of its teacher, where they exist.

    A cached predictor trained inside a run logs under ``<cache>/predictors/.train-<key>/``
    (:func:`~prediflow.tasks.pretrain.obtain_predictor_from`); a distilled one's teacher has
    its own key. Returns ``{"teacher": dir, "predictor": dir}`` for those present.
    """
    pcfg = plain(pcfg)
    found: dict[str, Path] = {}
    named = [("teacher", pcfg.get("teacher"))] if pcfg.get("teacher") else []
    for name, sub in [*named, ("predictor", pcfg)]:
        if not isinstance(sub, dict) or sub.get("ckpt", "auto") != "auto":
            continue
        path = predictor_cache_path(sub, cfg.paths.cache_dir, dm.signature(), training_recipe(dm))
        folder = training_dir(path)
        if folder.is_dir():
            found[name] = folder
    return found


def stage_convergence(pcfg: dict[str, Any], cfg: DictConfig, dm: Any) -> dict[str, Any]:
    """Convergence verdicts of a run's predictor stages (see :func:`stage_dirs`), each on its
    own plateau monitor (:func:`~prediflow.report.curves.stage_metric`)."""
    pcfg = plain(pcfg)
    stage_cfg = {"teacher": pcfg.get("teacher"), "predictor": pcfg}
    return {
        name: dict(run_convergence(d, stage_metric(stage_cfg[name], d)), dir=str(d))
        for name, d in stage_dirs(pcfg, cfg, dm).items()
    }
