"""Export predictor + refiner sampling for fixed N, M with ``torch.export`` (issue #17, item 4).

:class:`FixedSampler` is the tensor path of :meth:`PrediFlow.predict` for one (N, M, agg), with
the random numbers as inputs, so the exported graph is a deterministic function::

    human (B, T_o, J, 3), robot (B, T_o, K, 3) or None,
    noise_pred (B, N, L, D), noise_complete (B, N, L, D), noise_refine (B, N, M, L, D) or None
      -> futures (B, S, T_p, J, 3)

``noise_pred`` is SwiftDiff's start noise x_T, ``noise_complete`` the noise of its mask
completion (the observation noised to step 0), ``noise_refine`` the refiner's source noise Y_0
(``None`` for the deterministic refiners and for no refiner). :func:`draw_noise` draws them from a
``torch.Generator`` in the order ``predict`` does, so ``exported(**inputs)`` equals
``model.predict(..., generator=torch.Generator().manual_seed(seed))`` for the same seed
(``tests/test_export.py``: <= 1e-4 relative to eager float32).

:func:`export_pipeline` writes a ``.pt2`` file (``torch.export.save``); :func:`load_exported`
reads it with ``torch.export.load`` only: no prediflow, Lightning or Hydra at load time (the test
loads it in a subprocess where those imports are blocked).

Supported: the SwiftDiff predictor (one step; the DDIM predictors draw fresh completion noise at
every step and are refused), and the flow, MeanFlow, energy, deterministic and GCN refiners or
none. The input checks of ``predict`` (types, shapes, finiteness) are not in the graph: they
branch on values, which ``torch.export`` cannot trace; shapes are checked by the exported
program's own input guards.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from prediflow.inputs import flatten_poses
from prediflow.models.predictors.base import unwrap
from prediflow.models.predictors.diffusion import history_projector
from prediflow.models.predictors.swiftdiff import SwiftDiff
from prediflow.models.refiners.base import AGGREGATIONS, RegressionRefiner
from prediflow.models.refiners.energy import EnergyRefiner
from prediflow.models.refiners.flow import FlowRefiner
from prediflow.ops.dct import observation_dct
from prediflow.pipeline import PrediFlow

NOISE_NAMES = ("noise_pred", "noise_complete", "noise_refine")


class FixedSampler(nn.Module):
    """:meth:`PrediFlow.predict` for fixed N, M and agg, with the noise passed in.

    Args:
        model: the pipeline (its modules are shared, not copied; call ``eval()`` first).
        n: N coarse predictions.
        m: M residuals per coarse prediction.
        agg: ``"mean"`` or ``"all"``.

    Raises:
        ValueError: for a predictor other than SwiftDiff, an unsupported refiner, an unset
            alpha, bad counts or ``agg``.
    """

    def __init__(self, model: PrediFlow, n: int, m: int = 1, agg: str = "mean") -> None:
        super().__init__()
        if not (isinstance(n, int) and isinstance(m, int) and n >= 1 and m >= 1):
            raise ValueError(f"n and m must be integers >= 1, got {n!r}, {m!r}")
        if agg not in AGGREGATIONS:
            raise ValueError(f"agg must be one of {AGGREGATIONS}, got {agg!r}")
        inner = unwrap(model.predictor)
        if not isinstance(inner, SwiftDiff):
            raise ValueError(
                f"export supports the one-step SwiftDiff predictor, not {type(inner).__name__} "
                "(DDIM predictors draw new completion noise at every step)"
            )
        ref = model.refiner
        if ref is not None and not isinstance(
            ref, FlowRefiner | EnergyRefiner | RegressionRefiner
        ):
            raise ValueError(f"export does not support the refiner {type(ref).__name__}")
        if ref is not None and not torch.isfinite(ref.alpha):
            raise ValueError("the refiner's alpha was never set")
        self.model, self.predictor, self.refiner = model, inner, ref
        self.n, self.m, self.agg = n, m, agg
        # Stochastic refiners (flow, meanflow, energy) map given source noise to residuals.
        self.stochastic = callable(getattr(ref, "residuals_from_noise", None))
        proj = history_projector(inner.n_dct, inner.t_obs, inner.n_frames)  # (L, L)
        self.register_buffer("proj", proj.to(model.dct.dtype), persistent=False)

    def _condition(self, obs: Tensor) -> Tensor:
        """(B, T_o', P, 3) -> (B, L, 3P): DCT of the LastFrame-padded last T_o frames."""
        flat = flatten_poses(obs[:, -self.model.t_obs :])  # (B, T_o, 3P)
        return observation_dct(flat, self.model.dct)  # (B, L, 3P)

    def _coarse(self, cond_h: Tensor, noise_pred: Tensor, noise_complete: Tensor) -> Tensor:
        """SwiftDiff's one-step sample with mask completion: (B, L, D) -> (B, N, L, D).

        The steps of ``Predictor.sample`` and ``GaussianDiffusion.one_step_sample`` with the
        completion noise given instead of drawn.
        """
        pred, n = self.predictor, self.n
        B, L, D = cond_h.shape
        shift = pred.shift(pred.offset(cond_h))  # (B, L, D)
        cond = (cond_h - shift) / pred.data_scale  # (B, L, D) centred, scaled
        x0 = pred.diffusion.one_step_sample(
            pred.net,
            cond,
            n,
            pred.t_obs,
            pred.n_frames,
            pred.t_star,
            x_T=noise_pred,
            complete=False,
        ).reshape(B * n, L, D)  # (B N, L, D)
        obs = cond[:, None].expand(B, n, L, D).reshape(B * n, L, D)  # (B N, L, D)
        known = pred.diffusion.q_sample(obs, 0, noise_complete.reshape(B * n, L, D))
        x0 = x0 + self.proj.to(x0.dtype) @ (known - x0)  # mask completion, prev_t = 0
        return x0.view(B, n, L, D) * pred.data_scale + shift[:, None]  # (B, N, L, D)

    def _residuals(
        self, y_init: Tensor, cond_h: Tensor, cond_r: Tensor | None, noise: Tensor | None
    ) -> Tensor:
        """(B, N, L, D) coarse -> (B, N, M', L, D) residuals, as ``Refiner.refine_residuals``."""
        ref = self.refiner
        B, N, L, D = y_init.shape
        flat = y_init.reshape(B * N, L, D)  # (B N, L, D)
        h = cond_h.repeat_interleave(N, dim=0)  # (B N, L, D)
        r = None if cond_r is None else cond_r.repeat_interleave(N, dim=0)  # (B N, L, Dr)
        if not self.stochastic:
            res = ref._sample_residuals(flat, h, r, 1, ref.alpha, None)  # (B N, 1, L, D)
        else:
            x0 = noise.reshape(B * N * self.m, L, D)  # (B N M, L, D), rows (b n, m)
            res = ref.residuals_from_noise(flat, h, r, x0, ref.alpha)  # (B N, M, L, D)
        return res.reshape(B, N, *res.shape[1:])

    def forward(
        self,
        human: Tensor,
        robot: Tensor | None,
        noise_pred: Tensor,
        noise_complete: Tensor,
        noise_refine: Tensor | None = None,
    ) -> Tensor:
        """Futures from an observation and the noise (shapes in the module docstring).

        Returns:
            (B, S, T_p, J, 3) futures, S = N (``agg="mean"`` or a deterministic refiner) or
            N M (``agg="all"``).
        """
        cond_h = self._condition(human)  # (B, L, D)
        y_init = self._coarse(cond_h, noise_pred, noise_complete)  # (B, N, L, D)
        y = y_init
        if self.refiner is not None:
            cond_r = self._condition(robot) if self.model.needs_robot else None
            res = self._residuals(y_init, cond_h, cond_r, noise_refine)  # (B, N, M', L, D)
            if self.agg == "mean":
                y = y_init + res.mean(dim=2)  # (B, N, L, D)
            else:
                B, N, M = res.shape[:3]
                y = (y_init[:, :, None] + res).reshape(B, N * M, *y_init.shape[2:])
        return self.model.decode_future(y, human.shape[2])  # (B, S, T_p, J, 3)


def draw_noise(
    sampler: FixedSampler, batch: int = 1, generator: torch.Generator | None = None
) -> dict[str, Tensor | None]:
    """The noise :meth:`PrediFlow.predict` would draw, in its order, for ``batch`` observations.

    Args:
        sampler: the sampler the noise is for (its N, M, L, D, dtype and device).
        batch: B.
        generator: the RNG (the same seed as ``predict(generator=...)`` gives the same noise).

    Returns:
        ``{"noise_pred", "noise_complete", "noise_refine"}``; ``noise_refine`` is None for a
        deterministic refiner or none.
    """
    ref = sampler.model.dct
    L, D = sampler.predictor.n_dct, sampler.predictor.dim
    opts = {"generator": generator, "dtype": ref.dtype, "device": ref.device}
    shape = (batch, sampler.n, L, D)
    out: dict[str, Tensor | None] = {
        "noise_pred": torch.randn(shape, **opts),
        "noise_complete": torch.randn(shape, **opts),
        "noise_refine": None,
    }
    if sampler.stochastic:
        out["noise_refine"] = torch.randn(batch, sampler.n, sampler.m, L, D, **opts)
    return out


def example_inputs(sampler: FixedSampler, batch: int = 1, seed: int = 0) -> dict[str, Any]:
    """Inputs of the right shapes: a held-pose observation and :func:`draw_noise` of ``seed``."""
    model = sampler.model
    like = {"dtype": model.dct.dtype, "device": model.dct.device}
    human = torch.zeros(batch, model.t_obs, model.n_joints, 3, **like)
    robot = None
    if model.needs_robot:
        robot = torch.zeros(batch, model.t_obs, model.n_keypoints, 3, **like)
    noise = draw_noise(sampler, batch, torch.Generator(device=like["device"]).manual_seed(seed))
    return {"human": human, "robot": robot, **noise}


def export_sampler(
    model: PrediFlow,
    n: int,
    m: int = 1,
    agg: str = "mean",
    batch: int = 1,
    dynamic_batch: bool = False,
) -> torch.export.ExportedProgram:
    """``torch.export`` the sampler of ``model`` for fixed N, M and agg.

    Args:
        model: the pipeline (put in eval mode here).
        n, m, agg: the sampling settings baked into the graph.
        batch: B, the observations per call, fixed in the graph unless ``dynamic_batch``.
        dynamic_batch: export B as a dynamic dimension (any B >= 1; traced with B = 2, since
            an example with B = 1 would be specialised).

    Returns:
        The exported program; ``program.module()(**inputs)`` runs it.
    """
    sampler = FixedSampler(model.eval(), n, m, agg)
    inputs = example_inputs(sampler, max(batch, 2) if dynamic_batch else batch)
    shapes = None
    if dynamic_batch:
        dim = torch.export.Dim("batch", min=1)
        shapes = {k: None if v is None else {0: dim} for k, v in inputs.items()}
    with torch.no_grad():
        return torch.export.export(sampler, args=(), kwargs=inputs, dynamic_shapes=shapes)


def export_pipeline(
    model: PrediFlow,
    path: str | Path,
    n: int,
    m: int = 1,
    agg: str = "mean",
    batch: int = 1,
    dynamic_batch: bool = False,
) -> Path:
    """Export the sampler (:func:`export_sampler`) and save it with ``torch.export.save``.

    Returns:
        The written path (``.pt2`` is the conventional suffix).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.export.save(export_sampler(model, n, m, agg, batch, dynamic_batch), path)
    return path


def load_exported(path: str | Path) -> nn.Module:
    """Load an exported sampler (``torch.export.load``): a module taking the sampler's inputs.

    Its weights do not require gradients, so its outputs are plain tensors.
    """
    module = torch.export.load(str(path)).module()
    module.requires_grad_(False)
    return module
