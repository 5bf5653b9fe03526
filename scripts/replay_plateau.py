"""Replay the plateau stop on a finished run's logged val curve, e.g. validating less often.

Reads a run's CSV log (``csv/metrics.csv`` of a ``train.py`` run, a predictor stage's
``.train-*/csv/metrics.csv`` in the cache, or a run directory) and prints where ``PlateauStop``
would have stopped and which step's weights it would have kept, validating every epoch and every
k-th epoch. Training does not depend on when it is validated, so this answers "what would
``check_val_every_n_epoch=k`` change" without retraining (docs/results.md, "Stop 20").

    python scripts/replay_plateau.py RUN/csv/metrics.csv --planned-steps 3840 --every 1 2 3
    python scripts/replay_plateau.py STAGE/csv/metrics.csv --monitor val/ade_mean \
        --planned-steps 2048
"""

from __future__ import annotations

import argparse
from pathlib import Path

from prediflow.metrics.convergence import replay_plateau_stop
from prediflow.report.curves import read_curve


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", type=Path, help="a metrics.csv file or a run directory")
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
    # The report's reader: steps as PlateauStop saw them (Lightning logs at global_step - 1),
    # the last fit of a resumed run.
    curve = read_curve(args.csv, args.monitor)
    if curve is None:
        raise ValueError(f"{args.csv}: no column {args.monitor!r} with a value, or no CSV log")
    steps, values = curve.steps, curve.values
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
