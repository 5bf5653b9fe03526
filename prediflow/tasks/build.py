"""Build objects from a resolved config: the one place where shapes meet hyper-parameters.

Shape arguments (T_o, T_p, L, J, K) come from the data; every other constructor argument comes
from the YAML of the object's config group. Nothing is injected into sub-configs.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from torch import nn

from prediflow.models.registry import build_net

log = logging.getLogger(__name__)

REFINERS = ("flow", "meanflow", "energy", "det", "gcn", "none")


def plain(cfg: Any) -> Any:
    """OmegaConf node -> builtins (resolved); anything else unchanged."""
    if isinstance(cfg, DictConfig):
        # A composed test config may carry the hydra node; it is not part of the run config.
        keys = [k for k in cfg if k != "hydra"]
        # cfg[k] resolves interpolations; one that resolves to a node (e.g.
        # ``${oc.select:plateau_stop,null}`` -> a mapping) is converted too.
        return {k: plain(cfg[k]) for k in keys}
    if OmegaConf.is_list(cfg):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def dims_of(dm: Any) -> dict[str, Any]:
    """Shape facts of a set-up datamodule, as stored in model files."""
    has_robot = dm.has_robot
    return {
        "t_obs": dm.spec.t_obs,
        "t_pred": dm.spec.t_pred,
        "n_coeffs": int(dm.n_dct),
        "n_joints": dm.n_joints,
        "n_keypoints": int(dm.trials["train"][0].robot.shape[1]) if has_robot else None,
        "fps": dm.fps,
    }


def build_predictor_net(pcfg: Any, dims: dict[str, Any]) -> nn.Module:
    """Build ``predictor.net`` for the data (a registered class, never an imported target)."""
    pcfg = plain(pcfg)
    return build_net(
        "predictor",
        pcfg["net"],
        t_obs=dims["t_obs"],
        t_pred=dims["t_pred"],
        n_joints=dims["n_joints"],
        n_coeffs=dims["n_coeffs"],
    )


def build_refiner_net(rcfg: Any, dims: dict[str, Any], robot_cond: bool) -> nn.Module | None:
    """Build ``refiner.net`` (``None`` for refiner=none) for the data (registered classes only)."""
    rcfg = plain(rcfg)
    if rcfg is None or rcfg.get("net") is None:
        return None
    robot_dim = 3 * dims["n_keypoints"] if robot_cond else None
    return build_net(
        "refiner",
        rcfg["net"],
        n_coeffs=dims["n_coeffs"],
        dim=3 * dims["n_joints"],
        robot_dim=robot_dim,
    )


def config_hash(obj: Any) -> str:
    """Short stable hash of a (resolved) config fragment."""
    return hashlib.sha1(json.dumps(plain(obj), sort_keys=True).encode()).hexdigest()[:10]


def check_run_config(cfg: DictConfig) -> None:
    """Fail early, naming the key, on configurations that cannot run."""
    refiner = cfg.get("refiner")
    name = None if refiner is None else refiner.get("name")
    if name is not None and name not in REFINERS:
        raise ValueError(f"refiner={name!r} is unknown; choose one of {REFINERS}")
    ev = cfg.eval
    for key in ("n", "m", "val_n", "val_m"):
        if int(ev[key]) < 1:
            raise ValueError(f"eval.{key} must be >= 1 (N and M count samples), got {ev[key]}")
    if cfg.agg not in ("mean", "all"):
        raise ValueError(f"agg must be 'mean' or 'all', got {cfg.agg!r}")
    if cfg.robot_cond and name not in (None, "none") and cfg.data.get("n_keypoints") is None:
        raise ValueError(
            f"robot_cond=true but data={cfg.data.name} has no robot/partner stream "
            "(data.n_keypoints is null); run with robot_cond=false"
        )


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


def predictor_cache_path(
    pcfg: Any, cache_dir: str | Path, signature: str, recipe: dict[str, Any] | None = None
) -> Path:
    """Where ``predictor.ckpt=auto`` keeps the predictor for this data + predictor config.

    The key hashes the resolved predictor config without ``ckpt`` and, when given, the data
    module's training recipe (:func:`training_recipe`), so any change of architecture, sizes or
    training recipe gives another file.
    """
    key = dict(plain(pcfg))
    key.pop("ckpt", None)
    name = key.get("name", "predictor")
    if recipe is not None:
        key["recipe"] = recipe
    return Path(cache_dir) / "predictors" / f"{name}-{signature}-{config_hash(key)}.pt"
