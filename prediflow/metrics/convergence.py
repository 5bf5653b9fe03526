"""Has a training run reached its plateau? A verdict from its validation curve.

The project's criterion (issue "Converged at CPU scale"): a model is at its plateau when its
validation error improves by less than ``tol`` (1 %) over the last ``window_frac`` (quarter) of
training, measured in optimiser steps. :func:`plateau_verdict` makes that precise; it is a pure
function of the ``(step, value)`` points of a curve where lower is better.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

MIN_POINTS = 4
# The metric a plateau stop watches when its config names none (prediflow.lit.plateau.PlateauStop).
DEFAULT_MONITOR = "val/ade_median"


def _verdict(metric: str | None, window_frac: float, tol: float, **fields: Any) -> dict[str, Any]:
    """A verdict with every key present (``None`` where unknown)."""
    base: dict[str, Any] = {
        "metric": metric,
        "plateau": False,
        "rel_change": None,
        "window_steps": None,
        "last_step": None,
        "best": None,
        "best_step": None,
        "plateau_step": None,
        "n_points": 0,
        "n_nonfinite": 0,
        "window_frac": window_frac,
        "tol": tol,
        "reason": None,
    }
    return base | fields


def plateau_step(steps: Sequence[float], values: Sequence[float], tol: float) -> float | None:
    """The first step at which a curve came within ``tol`` (relative) of its overall best.

    Args:
        steps: ascending evaluation steps.
        values: the finite value at each step (lower is better).
        tol: relative tolerance, e.g. 0.01.

    Returns:
        The smallest ``steps[i]`` with ``values[i] - best <= tol * |best|``, or None if empty.
    """
    if not values:
        return None
    best = min(values)
    for step, value in zip(steps, values, strict=True):
        if value - best <= tol * abs(best):
            return step
    return None  # unreachable: the best itself qualifies


def plateau_verdict(
    steps: Sequence[float],
    values: Sequence[float],
    window_frac: float = 0.25,
    tol: float = 0.01,
    metric: str | None = None,
) -> dict[str, Any]:
    """Decide whether a validation curve (lower is better) has reached its plateau.

    Training runs from step 0 to ``last_step``, the last evaluation's step; the window is the last
    ``window_frac`` of it, ``(w0, last_step]`` with ``w0 = (1 - window_frac) * last_step``. With
    ``best_before`` the lowest value at steps ``<= w0`` and ``best_within`` the lowest inside the
    window::

        rel_change = (best_before - best_within) / |best_before|

    is the relative improvement the last quarter of training bought (negative when the window
    never got below the earlier best). The run is at its plateau when ``rel_change < tol``.

    Why best-vs-best and not e.g. ``(max - min) / final`` or first-vs-last of the window: single
    validation numbers are noisy (few windows, sampled predictions), and a range or an endpoint
    difference reads that noise as "still changing", so a flat noisy curve would never pass.
    A new best is what more training would buy; comparing the minima asks exactly whether the
    last quarter found a better model than the first three quarters did. A curve that rises in
    the window (over-fitting) is at its plateau too: training longer would not lower it.

    Non-finite values (NaN, inf) are dropped and counted in ``n_nonfinite``; points are sorted
    by step. Fewer than 4 finite points, or none on one side of ``w0``, give ``plateau=False``
    and a ``reason``.

    Args:
        steps: optimiser step of each evaluation.
        values: the validation metric at each step (lower is better).
        window_frac: the fraction of training at its end that must bring no improvement.
        tol: relative improvement below which the curve counts as flat (0.01 = 1 %).
        metric: the metric's name, copied into the verdict.

    Returns:
        ``{"metric", "plateau", "rel_change", "window_steps": [w0, last_step], "last_step",
        "best", "best_step", "plateau_step", "n_points", "n_nonfinite", "window_frac", "tol",
        "reason"}``. ``plateau_step`` is the first step within ``tol`` of the overall best (where
        the curve flattened; see :func:`plateau_step`); ``reason`` is None unless the verdict
        could not be reached.

    Raises:
        ValueError: if ``steps`` and ``values`` differ in length or ``window_frac`` is not in
            (0, 1).
    """
    if len(steps) != len(values):
        raise ValueError(f"{len(steps)} steps but {len(values)} values")
    if not 0.0 < window_frac < 1.0:
        raise ValueError(f"window_frac must be in (0, 1), got {window_frac}")
    points = sorted(
        (s, float(v))
        for s, v in zip(steps, values, strict=True)
        if math.isfinite(float(v)) and math.isfinite(float(s))
    )
    fields: dict[str, Any] = {"n_points": len(points), "n_nonfinite": len(steps) - len(points)}
    if len(points) < MIN_POINTS:
        return _verdict(metric, window_frac, tol, reason="too few evaluations", **fields)
    xs = [s for s, _ in points]
    ys = [v for _, v in points]
    last = xs[-1]
    w0 = (1.0 - window_frac) * last
    best = min(ys)
    fields |= {
        "window_steps": [w0, last],
        "last_step": last,
        "best": best,
        "best_step": xs[ys.index(best)],
        "plateau_step": plateau_step(xs, ys, tol),
    }
    before = [v for s, v in points if s <= w0]
    within = [v for s, v in points if s > w0]
    if not before or not within:
        side = "before" if not before else "inside"
        reason = f"no evaluation {side} the last {window_frac:g} of training"
        return _verdict(metric, window_frac, tol, reason=reason, **fields)
    best_before, best_within = min(before), min(within)
    if best_before != 0.0:
        rel = (best_before - best_within) / abs(best_before)
    else:
        rel = 0.0 if best_within >= 0.0 else math.inf
    return _verdict(metric, window_frac, tol, plateau=rel < tol, rel_change=rel, **fields)


def stop_decision(
    steps: Sequence[int],
    values: Sequence[float],
    window_frac: float,
    tol: float,
    min_steps: int,
    metric: str | None = None,
) -> tuple[bool, dict[str, Any]]:
    """Does a plateau stop end training after the last point of a curve, and on what verdict?

    True when :func:`plateau_verdict` says plateau and the last step is at least ``min_steps``
    (a stop's floor). The one decision of :class:`~prediflow.lit.plateau.PlateauStop` and of
    :func:`replay_plateau_stop`.

    Returns:
        ``(stop, verdict)``.
    """
    verdict = plateau_verdict(steps, values, window_frac, tol, metric)
    return bool(verdict["plateau"]) and int(steps[-1]) >= min_steps, verdict


def replay_plateau_stop(
    steps: Sequence[int],
    values: Sequence[float],
    every: int = 1,
    window_frac: float = 0.25,
    tol: float = 0.01,
    min_steps: int = 0,
) -> dict[str, Any]:
    """What :class:`~prediflow.lit.plateau.PlateauStop` decides on a logged val curve.

    Keeps every ``every``-th evaluation (the 2nd, 4th, ... for ``every=2``: what validating
    every ``every`` epochs sees when each logged point is one epoch) and stops at the first one
    whose :func:`plateau_verdict` says plateau at or after ``min_steps``. The training itself does
    not depend on when it is validated (validation draws from its own generator), so this is
    the decision the same run would have made, without rerunning it.

    Args:
        steps / values: the curve, one point per evaluation, in order.
        every: keep every ``every``-th point (>= 1).
        window_frac / tol / min_steps: PlateauStop's settings (``min_steps``: its
            ``min_frac`` times the planned optimiser steps).

    Returns:
        ``{"stopped_step", "best_step", "best", "n_points"}``: ``stopped_step`` None when the
        curve never reaches a plateau (training runs out); best among the kept points up to the
        stop (the weights PlateauStop restores).

    Raises:
        ValueError: for ``every < 1`` or curves of different lengths.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    if len(steps) != len(values):
        raise ValueError(f"{len(steps)} steps but {len(values)} values")
    kept_s: list[int] = []
    kept_v: list[float] = []
    best, best_step = math.inf, None
    for i, (s, v) in enumerate(zip(steps, values, strict=True)):
        if (i + 1) % every:
            continue
        kept_s.append(int(s))
        kept_v.append(float(v))
        if math.isfinite(float(v)) and float(v) < best:
            best, best_step = float(v), int(s)
        if stop_decision(kept_s, kept_v, window_frac, tol, min_steps)[0]:
            return {
                "stopped_step": int(s),
                "best_step": best_step,
                "best": best,
                "n_points": len(kept_s),
            }
    return {
        "stopped_step": None,
        "best_step": best_step,
        "best": best if best_step is not None else None,
        "n_points": len(kept_s),
    }
