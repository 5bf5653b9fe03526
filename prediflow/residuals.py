"""The refiner's training signal, without Lightning: DCT targets, conditions, coarse drafts, α.

For a batch of full windows the refiner learns the residual ``Y - Y_init`` between the DCT of
the true window and one coarse prediction of the frozen predictor (Algorithm 1). The residual
scale α (``1 / std`` of training residuals, :func:`prediflow.flow.path.estimate_alpha`) is
fitted once before training by :func:`estimate_refiner_alpha`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
from torch import Tensor

from prediflow.flow.path import estimate_alpha
from prediflow.inputs import flatten_poses
from prediflow.pipeline import PrediFlow


def window_features(model: PrediFlow, batch: dict[str, Tensor]) -> dict[str, Tensor | None]:
    """Target and conditions of full windows.

    Args:
        model: the pipeline.
        batch: ``human`` (B, T, J, 3) and optionally ``robot`` (B, T, K, 3) full windows.

    Returns:
        ``y`` (B, L, 3J) DCT of the window, ``cond_h`` (B, L, 3J) and ``cond_r`` (B, L, 3K) or
        ``None``: the conditions of the observed T_o frames only.
    """
    human, robot = batch["human"], batch.get("robot")  # (B, T, J, 3), (B, T, K, 3)
    y = model.encode(flatten_poses(human))  # (B, L, 3J)
    t_obs = model.t_obs  # the model conditions on the observed frames only
    obs_r = None if robot is None else robot[:, :t_obs]
    cond_h, cond_r = model.conditions(human[:, :t_obs], obs_r)
    return {"y": y, "cond_h": cond_h, "cond_r": cond_r}


def coarse_draft(model: PrediFlow, cond_h: Tensor) -> Tensor:
    """One coarse prediction per window from the frozen predictor: (B, L, D) -> (B, L, D)."""
    with torch.no_grad():
        return model.predictor.sample(cond_h, 1)[:, 0]  # (B, L, D)


def _to(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    return {k: v.to(device) if isinstance(v, Tensor) else v for k, v in batch.items()}


def estimate_refiner_alpha(
    model: PrediFlow,
    batches: Iterable[dict[str, Tensor]],
    n_batches: int,
    scale: float = 1.0,
    device: torch.device | str = "cpu",
) -> float:
    """α of ``model.refiner`` from the residuals of the first ``n_batches`` training batches.

    The coarse drafts draw from the global RNG, so the caller fixes when this runs: before
    ``fit``, on the device the refiner trains on.

    Args:
        model: the pipeline; moved to ``device``.
        batches: training batches (``human`` (B, T, J, 3), ``robot`` (B, T, K, 3)).
        n_batches: how many batches to use.
        scale: factor on the estimate (1.0: unit-variance residuals).
        device: where the drafts are computed.

    Returns:
        ``estimate_alpha(residuals) * scale``.
    """
    model.to(device)
    residuals = []
    for i, batch in enumerate(batches):
        if i >= n_batches:
            break
        f = window_features(model, _to(batch, torch.device(device)))
        residuals.append(f["y"] - coarse_draft(model, f["cond_h"]))  # (B, L, D)
    return estimate_alpha(torch.cat(residuals)) * scale
