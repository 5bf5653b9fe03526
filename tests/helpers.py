"""Helpers that several test modules share (test modules never import each other).

* :func:`write_tiny_model`: an untrained tiny pipeline model file (deployment, device and preset
  tests).
* :data:`CFG`, :func:`bmw`, :func:`write_run`: hand-written ``metrics.json`` run folders (report,
  calibration and viz tests).
* :func:`tiny_model`: a tiny in-memory pipeline on a datamodule (evaluation tests).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from omegaconf import DictConfig

from tests.conftest import compose_cfg, tiny_overrides


# ------------------------------------------------------------------------------ model files
def write_tiny_model(
    path: Path, out_dir: Path, cache_dir: Path, cfg: DictConfig | None = None
) -> Path:
    """An untrained tiny pipeline model file on hrc_sim_tiny (robot-conditioned flow refiner);
    ``cfg``: the composed run config to store (default: the tiny one)."""
    from prediflow.modelfile import save_model_file
    from prediflow.models.build import build_predictor_net, build_refiner_net, dims_of, plain
    from prediflow.tasks.common import setup_data

    if cfg is None:
        cfg = compose_cfg("train", tiny_overrides(out_dir, cache_dir))
    dm = setup_data(cfg)
    dims = dims_of(dm)
    refiner = build_refiner_net(cfg.refiner, dims, True)
    refiner.set_alpha(1.0)
    predictor = build_predictor_net(cfg.predictor, dims)
    return save_model_file(path, "pipeline", plain(cfg), dm.signature(), dims, predictor, refiner)


# ---------------------------------------------------------------------- metrics.json runs
# A run's config: the paper's PrediFlow (flow + robot + mean) on SwiftDiff.
CFG = {
    "refiner": "flow",
    "robot_cond": True,
    "agg": "mean",
    "predictor": "swiftdiff",
    "seed": 0,
    "n": 50,
    "m": 10,
    "n_steps": 1,
}


def bmw(values: tuple, **extra: float) -> dict[str, float]:
    """Metrics dict from ((ade B,M,W), (fde ...), (mmade ...), (mmfde ...))."""
    out = {}
    for metric, triple in zip(("ade", "fde", "mmade", "mmfde"), values, strict=True):
        for part, v in zip(("best", "median", "worst"), triple, strict=True):
            out[f"{metric}_{part}"] = v
    out.update(extra)
    return out


def write_run(
    root: Path,
    name: str,
    config: dict,
    test: dict,
    baselines: dict | None = None,
    timing: dict | None = None,
) -> Path:
    d = root / name
    d.mkdir(parents=True)
    timing = timing or {
        "predictor_s": 0.006,
        "refiner_s": 0.006,
        "total_s": 0.012,
        "device": "cpu",
    }
    (d / "metrics.json").write_text(
        json.dumps(
            {
                "val": test,
                "test": test,
                "baselines": baselines or {},
                "timing": timing,
                "config": config,
            }
        )
    )
    return d


# ----------------------------------------------------------------------- in-memory models
def tiny_model(dm, refiner: str):  # noqa: ANN001, ANN201
    from prediflow.models.predictors import SwiftDiff
    from prediflow.models.predictors.base import FrozenPredictor
    from prediflow.models.refiners import DeterministicRefiner, FlowRefiner
    from prediflow.pipeline import PrediFlow

    t_obs, t_pred, L, D = dm.spec.t_obs, dm.spec.t_pred, dm.n_dct, 3 * dm.n_joints
    torch.manual_seed(0)
    predictor = SwiftDiff(t_obs, t_pred, dm.n_joints, L, 0.1, latent=16, depth=1)
    net = {"latent": 16, "depth": 1, "n_heads": 2, "ff_dim": 16, "dropout": 0.0}
    ref = (FlowRefiner if refiner == "flow" else DeterministicRefiner)(L, D, None, **net)
    ref.set_alpha(10.0)
    return PrediFlow(FrozenPredictor(predictor), ref, t_obs, t_pred, L, False)
