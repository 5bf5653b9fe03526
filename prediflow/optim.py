"""Learning-rate schedule: linear warm-up, then cosine annealing (the paper's recipe)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import torch
from torch import nn
from torch.optim.lr_scheduler import LambdaLR


def warmup_cosine(
    step: int, total_steps: int, warmup_steps: int, min_factor: float = 0.0
) -> float:
    """Multiplicative lr factor at ``step``.

    Rises linearly from ``1/warmup_steps`` to 1 over ``warmup_steps`` steps, then follows
    ``min + (1 - min) * (1 + cos(pi * progress)) / 2`` down to ``min_factor`` at ``total_steps``.
    """
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / warmup_steps
    span = max(total_steps - warmup_steps, 1)
    progress = min(max(step - warmup_steps, 0) / span, 1.0)
    return min_factor + (1.0 - min_factor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def warmup_cosine_optimizer(
    params: Iterable[nn.Parameter],
    lr: float,
    weight_decay: float,
    warmup_frac: float,
    total_steps: int,
) -> dict[str, Any]:
    """AdamW with :func:`warmup_cosine` stepped per batch, in Lightning's return format."""
    opt = torch.optim.AdamW(list(params), lr=lr, weight_decay=weight_decay)
    total = max(int(total_steps), 1)
    warm = int(math.ceil(warmup_frac * total))
    sched = LambdaLR(opt, lambda s: warmup_cosine(s, total, warm))
    return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def ema_decay_at(step: int, decay: float, warmup: float) -> float:
    """EMA decay at optimiser ``step`` (0-based) with warm-up: ``min(decay, (1+t)/(warmup+t))``.

    Without warm-up the EMA of a short run still holds ``decay**steps`` of the random init
    (0.995**384 = 15 % after 12 CPU epochs of 32 steps); with it the EMA starts as an average of
    the first iterates and reaches ``decay`` after about ``warmup / (1 - decay)`` steps. The
    formula is the warm-up of TensorFlow's ``ExponentialMovingAverage(num_updates=...)``.
    ``warmup <= 0`` turns it off.
    """
    if warmup <= 0:
        return decay
    return min(decay, (1.0 + step) / (warmup + step))


@torch.no_grad()
def ema_update(ema: nn.Module, model: nn.Module, decay: float) -> None:
    """``ema ← decay·ema + (1 − decay)·model`` for parameters; buffers are copied.

    One multi-tensor ``lerp`` over all parameters (the per-tensor loop cost a few % of a CPU
    step; ``scripts/bench_train.py``).
    """
    e_params, m_params = list(ema.parameters()), list(model.parameters())
    if len(e_params) != len(m_params):
        raise ValueError(f"EMA has {len(e_params)} parameters, the model {len(m_params)}")
    if e_params:
        torch._foreach_lerp_(e_params, m_params, 1.0 - decay)
    for e, b in zip(ema.buffers(), model.buffers(), strict=True):
        e.copy_(b)
