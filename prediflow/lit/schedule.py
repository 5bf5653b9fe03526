"""Learning-rate schedule: linear warm-up, then cosine annealing (the paper's recipe)."""

from __future__ import annotations

import math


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
