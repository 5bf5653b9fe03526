"""What a sweep optimises: ``cfg.optimized_metric`` read from a run's metrics (e.g. ``val/ade_median``)."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig


def objective(cfg: DictConfig, metrics: dict[str, Any]) -> float | None:
    """Return ``metrics[split][name]`` for ``cfg.optimized_metric = "split/name"`` (else None).

    Raises:
        KeyError: the metric is not among the run's results (a typo in the sweep config).
    """
    key = cfg.get("optimized_metric")
    if not key:
        return None
    split, name = key.split("/", 1)
    try:
        return float(metrics[split][name])
    except KeyError as err:
        have = sorted(metrics.get(split, {})) if isinstance(metrics.get(split), dict) else []
        raise KeyError(f"optimized_metric={key!r} not in the run's metrics; {split} has {have}") from err
