"""Helpers that several test modules share (test modules never import each other).

* :func:`write_tiny_model`: an untrained tiny pipeline model file (deployment, device and preset
  tests).
* :data:`CFG`, :func:`bmw`, :func:`write_run`: hand-written ``metrics.json`` run folders (report,
  calibration and viz tests).
* :func:`tiny_model`: a tiny in-memory pipeline on a datamodule (evaluation tests).
* :func:`two_point_residuals`, :func:`train_on_two_point_residuals`: a residual law with a
  known spread, and a refiner trained on it (the one-step spread tests of the stochastic
  refiners).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from omegaconf import DictConfig

from prediflow.flow import estimate_alpha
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


# ------------------------------------------------------------------ two-point residual law
def two_point_residuals(
    batch: int, g: torch.Generator, scale: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(y, y_init, cond_h)``, each (B, L, D) with (L, D) = ``scale.shape``: the residual
    ``y - y_init`` is ``+-scale`` with the sign drawn per window (std = ``scale``), independent
    of the inputs."""
    shape = (batch, *scale.shape)
    y_init, cond_h = torch.randn(shape, generator=g), torch.randn(shape, generator=g)
    sign = torch.where(torch.rand(batch, 1, 1, generator=g) < 0.5, -1.0, 1.0)
    return y_init + scale * sign, y_init, cond_h


def train_on_two_point_residuals(
    ref: torch.nn.Module, steps: int, n_dct: int, dim: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Train ``ref`` (Adam, lr 2e-3, batches of 128) on a two-point residual of std 0.1 on the
    first 2 coefficients x 3 coordinates (0 elsewhere); α fitted on 2048 windows first.

    Returns:
        ``(residuals, active)``: 32 scaled residuals of each of 64 new windows
        (64, 32, L, D), and the (L, D) mask of the coordinates whose residual is not 0.
    """
    g = torch.Generator().manual_seed(1)
    scale = torch.zeros(n_dct, dim)
    scale[:2, :3] = 0.1
    y, y_init, _ = two_point_residuals(2048, g, scale)
    ref.set_alpha(estimate_alpha(y - y_init))
    opt = torch.optim.Adam(ref.parameters(), 2e-3)
    for _ in range(steps):
        y, y_init, cond_h = two_point_residuals(128, g, scale)
        loss = ref.loss(y, y_init, cond_h)
        opt.zero_grad()
        loss.backward()
        opt.step()
    ref.eval()
    _, y_init, cond_h = two_point_residuals(64, g, scale)
    res = ref.refine_residuals(
        y_init[:, None], cond_h, None, m=32, generator=torch.Generator().manual_seed(0)
    )
    return res[:, 0] * ref.alpha, scale > 0  # (64, 32, L, D) scaled residuals
