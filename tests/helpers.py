"""Helpers that several test modules share (test modules never import each other).

* :func:`write_tiny_model`: an untrained tiny pipeline model file (deployment, device and preset
  tests).
* :data:`CFG`, :func:`bmw`, :func:`write_run`: hand-written ``metrics.json`` run folders (report,
  calibration and viz tests).
* :func:`tiny_model`: a tiny in-memory pipeline on a datamodule (evaluation tests).
* :func:`two_point_residuals`, :func:`train_on_two_point_residuals`: a residual law with a
  known spread, and a refiner trained on it (the one-step spread tests of the stochastic
  refiners).
* :func:`toy_trials`, :func:`n_windows`, :data:`NPZ`: smooth synthetic trials for npz folders
  (cross-data and ood-split tests).
* :func:`write_handover_pickles`, :data:`TINY_HANDOVER`: synthetic handover recordings in the
  dataset's pickle format, and experiment=handover_cpu shrunk to seconds (handover runs).
* :func:`entry_env`: the environment the entry points and scripts run in as subprocesses.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from prediflow.data.trial import Skeleton, Trial
from prediflow.data.windows import window_starts
from prediflow.flow import estimate_alpha
from tests.conftest import compose_cfg, tiny_overrides


# ------------------------------------------------------------------------------- subprocesses
def entry_env(cache: Path | None = None, **extra: str) -> dict[str, str]:
    """This process's environment for an entry point run as a subprocess: one torch thread,
    W&B offline, the model cache at ``cache`` (``None``: the environment's), plus ``extra``."""
    env = dict(os.environ, OMP_NUM_THREADS="1", WANDB_MODE="offline", **extra)
    if cache is not None:
        env["PREDIFLOW_CACHE"] = str(cache)
    return env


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


# ------------------------------------------------------------------ synthetic trial folders
# The npz defaults (conf/data/npz.yaml): windows of 0.5 + 2 s at a 0.5 s stride.
OBS_S, PRED_S, STRIDE_S = 0.5, 2.0, 0.5
# Training on the folders: their skeleton and robot sizes (conf/data/npz.yaml leaves them null).
NPZ = ("data=npz", "data.n_joints=4", "data.n_keypoints=3")


def toy_trials(
    n_joints: int = 4,
    n_keypoints: int = 3,
    fps: float = 60.0,
    seconds: tuple[float, ...] = (6.0, 6.0, 5.0, 4.0, 3.0),
    splits: tuple[str, ...] = ("train", "train", "train", "val", "test"),
    seed: int = 0,
) -> list[Trial]:
    """Smooth synthetic trials: a skeleton swaying near 1 m height and a robot sweeping nearby.

    ``human`` is (T, J, 3) and ``robot`` (T, K, 3), T = ``seconds * fps`` per trial.
    """
    rng = np.random.default_rng(seed)
    skeleton = Skeleton(
        f"toy_{n_joints}", tuple(f"j{j}" for j in range(n_joints)), (-1, *range(n_joints - 1))
    )
    trials = []
    for i, (length, split) in enumerate(zip(seconds, splits, strict=True)):
        t = np.arange(int(round(length * fps))) / fps  # (T,)
        rest = rng.normal(0.0, 0.1, (n_joints, 3)) + np.array([0.5, 0.0, 1.0])  # (J, 3)
        sway = rng.normal(0.0, 0.05, 3) * np.sin(2 * np.pi * rng.uniform(0.2, 0.6) * t)[:, None]
        human = rest[None] + sway[:, None, :]  # (T, J, 3)
        arm = np.linspace(0.0, 0.6, n_keypoints)[:, None] * np.array([1.0, 0.0, 0.3])  # (K, 3)
        turn = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=1)  # (T, 3)
        robot = arm[None] * turn[:, None, :] + np.array([0.0, 0.0, 0.1])  # (T, K, 3)
        trials.append(
            Trial(
                human=human,
                fps=fps,
                skeleton=skeleton,
                trial_id=f"trial{i}",
                subject=f"p{i}",
                split=split,
                robot=robot,
                robot_name="toy_arm",
                keypoint_names=tuple(f"k{k}" for k in range(n_keypoints)),
            )
        )
    return trials


def n_windows(trials: list[Trial], fps: float) -> int:
    """Every fixed-stride window of every trial (the count ``splits=[all]`` must score)."""
    total = int(round(OBS_S * fps)) + int(round(PRED_S * fps))
    stride = int(round(STRIDE_S * fps))
    return sum(len(window_starts(t.n_frames, total, stride)) for t in trials)


# ------------------------------------------------------------------ synthetic handover files
#: experiment=handover_cpu at experiment=tiny's sizes (what conf/experiment/tiny.yaml sets,
#: except its data): seconds per run on synthetic recordings.
TINY_HANDOVER = (
    "experiment=handover_cpu",
    "size=tiny",
    "recipe=tiny",
    "logger=csv",
    "callbacks=none",
    "+callbacks.progress=null",
    "trainer.max_epochs=1",
    "trainer.log_every_n_steps=1",
    "+trainer.enable_progress_bar=false",
    "data.samples_per_epoch=64",
    "data.batch_size=32",
    "data.eval_batch_size=16",
    "data.max_eval_windows=12",
    "optim.alpha_batches=1",
    "eval.n=4",
    "eval.m=2",
    "eval.val_n=2",
    "eval.val_m=2",
    "eval.predictor_val_n=2",
    "eval.timing_warmup=1",
    "eval.timing_runs=2",
    "eval.shrink_grid=[0.0,0.5,1.0]",
)


def write_handover_pickles(root: Path, n_normal: int = 10, n_variation: int = 3) -> Path:
    """``<root>/whole_motions/motion_{normal,variation}_<i>.pkl`` like the real files.

    Each recording (100-129 frames at 30 Hz) has a receiver walking in along -x past a giver
    standing at the origin who holds out an object moving slowly towards -x, so the object
    changes hands (the phases have a transfer) in every file.
    """
    folder = root / "whole_motions"
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for kind, n in (("normal", n_normal), ("variation", n_variation)):
        for i in range(n):
            T = int(rng.integers(100, 130))
            t = np.arange(T, dtype=np.float64)
            walk = np.stack([2.0 - 0.04 * t, 0.05 * np.sin(t / 7), np.zeros(T)], axis=1)
            receiver = rng.normal(0, 0.2, (34, 3)) + [0.0, 0.0, 1.0] + walk[:, None]  # (T, 34, 3)
            giver = np.broadcast_to(rng.normal(0, 0.2, (34, 3)) + [0.0, 0.0, 1.0], (T, 34, 3))
            obj = np.stack([0.3 - 0.003 * t, np.zeros(T), np.ones(T)], axis=1)  # (T, 3)
            data = {
                "pose_receiver": receiver,
                "pose_giver": np.ascontiguousarray(giver),
                "pose_object": obj,
                "quat_object": np.tile([1.0, 0.0, 0.0, 0.0], (T, 1)),
            }
            (folder / f"motion_{kind}_{i}.pkl").write_bytes(pickle.dumps(data, protocol=4))
    return root


def fit_conf_refiner_two_steps(tmp_path: Path, cache_dir: Path, refiner: str) -> dict:
    """Build ``refiner=<name>`` with the robot from the tiny train config, fit it 2 steps.

    The refiner comes through the registry (``build_refiner_net``) on a random SwiftDiff; α is
    estimated on one batch. Returns ``cfg``, ``dm``, ``dims``, ``refiner``, ``model`` (eval
    mode, after training), ``trainer``, ``before`` (the refiner's state before training) and
    ``human``/``robot``: (1, T_o, ., 3) observations of the first test window.
    """
    from hydra.utils import instantiate
    from torch.utils.data import DataLoader

    from prediflow.lit.refiner_module import RefinerModule
    from prediflow.models.build import build_predictor_net, build_refiner_net, dims_of
    from prediflow.models.predictors.base import FrozenPredictor
    from prediflow.pipeline import PrediFlow
    from prediflow.residuals import estimate_refiner_alpha
    from prediflow.tasks.common import setup_data

    cfg = compose_cfg("train", [*tiny_overrides(tmp_path, cache_dir), f"refiner={refiner}"])
    dm = setup_data(cfg)
    dims = dims_of(dm)
    net = build_refiner_net(cfg.refiner, dims, robot_cond=True)  # through the registry
    predictor = FrozenPredictor(build_predictor_net(cfg.predictor, dims))
    model = PrediFlow(predictor, net, dims.t_obs, dims.t_pred, dims.n_dct, True)
    module = RefinerModule(model, lr=1e-3, val_n=2, val_m=2, fps=dm.fps)
    loader = DataLoader(dm.train_dataset(epoch=0), batch_size=dm.batch_size)
    module.set_alpha(estimate_refiner_alpha(model, loader, n_batches=1))
    trainer = instantiate(
        cfg.trainer, logger=False, max_steps=2, limit_val_batches=1, enable_checkpointing=False
    )
    before = {k: v.clone() for k, v in net.state_dict().items()}
    trainer.fit(module, datamodule=dm)
    model.eval()
    item = dm.eval_dataset("test")[0]
    return {
        "cfg": cfg,
        "dm": dm,
        "dims": dims,
        "refiner": net,
        "model": model,
        "trainer": trainer,
        "before": before,
        "human": item["human"][None, : dims.t_obs],
        "robot": item["robot"][None, : dims.t_obs],
    }
