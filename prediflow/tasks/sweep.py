"""What a sweep optimises: ``cfg.optimized_metric`` read from a run's metrics.

``optimized_metric`` is ``"section/name"`` (e.g. ``val/ade_median``, ``timing/predictor_s``) or a
list of them for a multi-objective Optuna study.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, ListConfig


def _lookup(metrics: dict[str, Any], key: str) -> float:
    section, name = key.split("/", 1)
    block = metrics.get(section)
    if not isinstance(block, dict) or name not in block or block[name] is None:
        have = sorted(block) if isinstance(block, dict) else []
        raise KeyError(f"optimized_metric {key!r} not in the run's metrics; {section} has {have}")
    return float(block[name])


def objective_keys(metric: Any) -> list[str]:
    """``optimized_metric`` (one key or a list of them) as a list of keys, one per objective."""
    if isinstance(metric, ListConfig | list | tuple):
        return [str(k) for k in metric]
    return [str(metric)]


def objective(cfg: DictConfig, metrics: dict[str, Any]) -> float | list[float] | None:
    """The value(s) a sweep minimises, or ``None`` when no ``optimized_metric`` is set.

    Raises:
        KeyError: the metric is not among the run's results (a typo in the sweep config).
    """
    key = cfg.get("optimized_metric")
    if not key:
        return None
    values = [_lookup(metrics, k) for k in objective_keys(key)]
    return values if isinstance(key, ListConfig | list | tuple) else values[0]
