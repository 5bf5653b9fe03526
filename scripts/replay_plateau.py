"""Replay the plateau stop on a finished run's logged val curve, e.g. validating less often.

Reads a run's CSV log (``csv/metrics.csv`` of a ``train.py`` run, or a predictor stage's
``.train-*/csv/metrics.csv`` in the cache) and prints where ``PlateauStop`` would have stopped and
which step's weights it would have kept, validating every epoch and every k-th epoch. Training does
not depend on when it is validated, so this answers "what would ``check_val_every_n_epoch=k``
change" without retraining (docs/results.md, "Stop 20").

    python scripts/replay_plateau.py RUN/csv/metrics.csv --planned-steps 3840 --every 1 2 3
    python scripts/replay_plateau.py STAGE/csv/metrics.csv --monitor val/ade_mean \
        --planned-steps 2048
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from prediflow.metrics.convergence import replay_plateau_stop


def read_curve(path: Path, monitor: str) -> tuple[list[int], list[float]]:
    """``(steps, values)`` of ``monitor`` in a CSV log, as PlateauStop saw them.

    Lightning logs a validation at ``global_step - 1``; PlateauStop reads ``global_step``, so
    steps are shifted by one.

    Raises:
        ValueError: when the file has no ``monitor`` column or no value in it.
    """
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or monitor not in rows[0]:
        have = sorted(rows[0]) if rows else []
        raise ValueError(f"{path}: no column {monitor!r}; columns: {have}")
    pts = [(int(r["step"]) + 1, float(r[monitor])) for r in rows if r.get(monitor)]
    if not pts:
        raise ValueError(f"{path}: column {monitor!r} holds no value")
    return [s for s, _ in pts], [v for _, v in pts]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", type=Path)
    ap.add_argument("--monitor", default="val/ade_median")
    ap.add_argument(
        "--planned-steps",
        type=int,
        required=True,
        help="the run's planned optimiser steps (epochs x steps per epoch)",
    )
    ap.add_argument("--every", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--window-frac", type=float, default=0.25)
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--min-frac", type=float, default=0.25)
    args = ap.parse_args(argv)
    steps, values = read_curve(args.csv, args.monitor)
    min_steps = int(args.min_frac * args.planned_steps)
    print(f"{args.csv}: {len(steps)} evaluations of {args.monitor}, last at step {steps[-1]}")
    for k in args.every:
        r = replay_plateau_stop(steps, values, k, args.window_frac, args.tol, min_steps)
        stop = (
            f"no stop by step {steps[-1]} (the log's end: it trains on)"
            if r["stopped_step"] is None
            else f"stopped at {r['stopped_step']}"
        )
        print(
            f"  every {k}: {stop}, best {r['best']:.4f} at step {r['best_step']} "
            f"({r['n_points']} evaluations)"
        )


if __name__ == "__main__":
    main()
