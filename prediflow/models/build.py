"""Build networks from a resolved config and the data's shapes: the one place they meet.

Shape arguments (T_o, T_p, L, J, K) come from the data as one :class:`Dims`; every other
constructor argument comes from the YAML of the object's config group. Nothing is injected into
sub-configs, and networks are built only from the fixed registry
(:mod:`prediflow.models.registry`), so a config read from a model file cannot import anything.

This module sits beneath :mod:`prediflow.pipeline` and the training code: models and data below
it, the pipeline, Lightning modules and tasks above it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf
from torch import nn

from prediflow.models.registry import build_net


@dataclass(frozen=True)
class Dims:
    """The shape facts of a dataset that a network is built for (stored in model files).

    Args:
        t_obs: T_o observed frames.
        t_pred: T_p predicted frames.
        n_dct: L DCT coefficients kept (the data config's ``n_dct``; model files written before
            the rename call it ``n_coeffs``, :func:`prediflow.modelfile.current_dims`).
        n_joints: J human joints.
        n_keypoints: K robot (or partner) keypoints; ``None`` for data without that stream.
        fps: frame rate in Hz; ``None`` in model files written before it was recorded.
    """

    t_obs: int
    t_pred: int
    n_dct: int
    n_joints: int
    n_keypoints: int | None = None
    fps: float | None = None

    @property
    def n_frames(self) -> int:
        """T = T_o + T_p."""
        return self.t_obs + self.t_pred

    def robot_dim(self, robot_cond: bool) -> int | None:
        """Dr = 3K, the refiner's robot input, or ``None`` without robot conditioning."""
        if not robot_cond:
            return None
        if self.n_keypoints is None:
            raise ValueError("robot_cond=true but the data have no robot stream (n_keypoints)")
        return 3 * self.n_keypoints

    def as_dict(self) -> dict[str, Any]:
        """The plain mapping a model file stores (keys in field order; no ``fps`` if unknown)."""
        out = dataclasses.asdict(self)
        if out["fps"] is None:
            del out["fps"]  # a model file's fps, when present, must be a number
        return out

    @classmethod
    def of(cls, value: Dims | Mapping[str, Any]) -> Dims:
        """``value`` itself, or the ``Dims`` of a stored mapping (a model file's ``dims``).

        Raises:
            ValueError: if a required entry (t_obs, t_pred, n_dct, n_joints) is missing.
        """
        if isinstance(value, Dims):
            return value
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [k for k in names[:4] if value.get(k) is None]
        if missing:
            raise ValueError(f"dims lack {missing}")
        return cls(**{k: value[k] for k in names if k in value})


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


def dims_of(dm: Any) -> Dims:
    """Shape facts of a set-up datamodule, under the names the data config uses."""
    has_robot = dm.has_robot
    return Dims(
        t_obs=dm.spec.t_obs,
        t_pred=dm.spec.t_pred,
        n_dct=int(dm.n_dct),
        n_joints=dm.n_joints,
        n_keypoints=int(dm.trials["train"][0].robot.shape[1]) if has_robot else None,
        fps=dm.fps,
    )


def robot_conditioned(cfg: Any) -> bool:
    """Whether a run config's refiner takes the robot: ``robot_cond`` and a refiner to take it.

    ``refiner=none`` (or a config without a refiner) never does, whatever ``robot_cond`` says.
    """
    refiner = cfg.get("refiner") or {}
    return bool(cfg.get("robot_cond", False)) and refiner.get("name") not in (None, "none")


def train_mode(pcfg: Any) -> str:
    """How a predictor config is trained: ``distill`` (from its teacher) or ``data``."""
    return str(((pcfg or {}).get("train") or {}).get("mode", "data"))


def predictor_seed(pcfg: Any) -> int | None:
    """A predictor config's own training seed (``predictor.seed``), or None.

    None (the default): the predictor is trained from the seed of the run that first needs it and
    cached without the seed in its key, so runs of every seed share it. An int: it is trained
    from that seed and keyed by it, so ``seed=1 predictor.seed=1`` varies the predictor too.
    """
    seed = (pcfg or {}).get("seed")
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"predictor.seed must be an integer or null, got {seed!r}")
    return seed


def diffusion_prediction(pcfg: Any) -> str | None:
    """The ``prediction`` (eps, v, x0) of a diffusion predictor or of a distilled one's teacher
    (None: not a diffusion model, e.g. DLow or SwiftDiff trained on data)."""
    if train_mode(pcfg) == "distill" and "teacher" in pcfg:
        return diffusion_prediction(pcfg["teacher"])
    value = (pcfg.get("net") or {}).get("prediction")
    return None if value is None else str(value)


def predictor_width(pcfg: Any) -> int | None:
    """The latent width of a predictor config's network (``predictor.net.latent``), or None for
    a network without one (DLow: ``nz`` and ``hidden``); ``size=cpu`` and ``size=cpu_wide``
    differ here."""
    value = ((pcfg or {}).get("net") or {}).get("latent")
    return None if value is None else int(value)


def teacher_width(pcfg: Any) -> int | None:
    """The latent width of a distilled predictor's teacher, or None when trained on data."""
    if train_mode(pcfg) != "distill" or "teacher" not in pcfg:
        return None
    return predictor_width(pcfg["teacher"])


def build_predictor_net(pcfg: Any, dims: Dims | Mapping[str, Any]) -> nn.Module:
    """Build ``predictor.net`` for the data (a registered class, never an imported target)."""
    pcfg, dims = plain(pcfg), Dims.of(dims)
    return build_net(
        "predictor",
        pcfg["net"],
        t_obs=dims.t_obs,
        t_pred=dims.t_pred,
        n_joints=dims.n_joints,
        n_dct=dims.n_dct,
    )


def build_refiner_net(
    rcfg: Any, dims: Dims | Mapping[str, Any], robot_cond: bool
) -> nn.Module | None:
    """Build ``refiner.net`` (``None`` for refiner=none) for the data (registered classes only).

    The refiner's ``robot_dim`` (``None`` or 3K) is the single record of whether a model
    conditions on the robot; :class:`~prediflow.pipeline.PrediFlow` reads it from there.
    """
    rcfg, dims = plain(rcfg), Dims.of(dims)
    if rcfg is None or rcfg.get("net") is None:
        return None
    return build_net(
        "refiner",
        rcfg["net"],
        n_dct=dims.n_dct,
        dim=3 * dims.n_joints,
        robot_dim=dims.robot_dim(robot_cond),
    )
