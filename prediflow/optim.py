"""Learning-rate schedule (linear warm-up, then cosine annealing: the paper's recipe), the EMA of
weights and the BatchNorm statistics of an averaged network."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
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


def batchnorm_layers(module: nn.Module) -> list[nn.modules.batchnorm._BatchNorm]:
    """The BatchNorm layers of ``module`` (the GCN refiner has them; the others have none)."""
    return [m for m in module.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


@torch.no_grad()
def reestimate_batchnorm(
    module: nn.Module, forward: Callable[[Any], Any], inputs: Iterable[Any]
) -> int:
    """Recompute the BatchNorm running statistics of ``module`` for its current weights.

    An EMA copy's BatchNorm buffers come from the live model (:func:`ema_update` copies them),
    so they describe the live weights' activations, not the averaged weights'; measured on the
    GCN refiner this cost ~10 % val median ADE (docs/results.md, "Stop 23"). As for averaged
    weights (Izmailov et al. 2018, SWA: ``torch.optim.swa_utils.update_bn``), the statistics are
    reset and re-estimated as the cumulative average over ``inputs``, with only the BatchNorm
    layers in training mode (dropout stays off); every mode and momentum is restored.

    Args:
        module: the network (e.g. the EMA refiner).
        forward: runs ``module`` on one element of ``inputs`` (its output is discarded).
        inputs: the batches to estimate on (at least one, or nothing is changed).

    Returns:
        The number of BatchNorm layers re-estimated (0: none, or no inputs).
    """
    layers = batchnorm_layers(module)
    inputs = list(inputs)
    if not layers or not inputs:
        return 0
    modes = {m: m.training for m in module.modules()}
    momenta = {layer: layer.momentum for layer in layers}
    module.eval()
    for layer in layers:
        layer.reset_running_stats()
        layer.momentum = None  # cumulative average over the batches
        layer.train()
    try:
        for batch in inputs:
            forward(batch)
    finally:
        for m, mode in modes.items():
            m.train(mode)
        for layer, momentum in momenta.items():
            layer.momentum = momentum
    return len(layers)
