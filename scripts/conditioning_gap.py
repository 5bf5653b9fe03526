"""Does a conditioning stream help or overfit? Train loss and val error of two runs, step by step.

Reads the Lightning CSV logs of two refiner runs that differ in one input (e.g. the handover
refiner with and without the partner stream, ``robot_cond=true`` / ``false``) and prints, at the
validation steps both logged, each run's training loss (``train/loss_epoch``) and val median ADE
(``val/ade_median``), and their ratios. A stream that lets the refiner fit the training windows
better (lower train loss) while the val error rises is overfitting through it; one that lowers
both helps.

    python scripts/conditioning_gap.py RUN_WITH RUN_WITHOUT [--every 10]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from prediflow.report.curves import Curve, read_curve

TRAIN, VAL = "train/loss_epoch", "val/ade_median"


def value_at(curve: Curve, step: int) -> float:
    """The curve's value at the last logged step <= ``step`` (NaN before its first step)."""
    best = math.nan
    for s, v in zip(curve.steps, curve.values, strict=True):
        if s > step:
            break
        best = v
    return best


def gap_rows(
    with_train: Curve, with_val: Curve, without_train: Curve, without_val: Curve, every: int = 10
) -> list[tuple[int, float, float, float, float]]:
    """``(step, train with, train without, val with, val without)`` at every ``every``-th val
    step both runs reached (the last shared one always included)."""
    shared = sorted(set(with_val.steps) & set(without_val.steps))
    picked = shared[::every] + ([shared[-1]] if shared and (len(shared) - 1) % every else [])
    return [
        (
            s,
            value_at(with_train, s),
            value_at(without_train, s),
            value_at(with_val, s),
            value_at(without_val, s),
        )
        for s in picked
    ]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("with_run", type=Path, help="run directory with the stream")
    parser.add_argument("without_run", type=Path, help="run directory without it")
    parser.add_argument("--every", type=int, default=10, help="print every k-th val step")
    args = parser.parse_args(argv)
    curves = {}
    for name, run in (("with", args.with_run), ("without", args.without_run)):
        for key in (TRAIN, VAL):
            curve = read_curve(run, key)
            if curve is None:
                print(f"{run}: no {key} in its CSV log", file=sys.stderr)
                return 2
            curves[name, key] = curve
    rows = gap_rows(
        curves["with", TRAIN],
        curves["with", VAL],
        curves["without", TRAIN],
        curves["without", VAL],
        args.every,
    )
    print(f"with: {args.with_run}\nwithout: {args.without_run}")
    print("step | train loss with / without (ratio) | val median ADE with / without (ratio)")
    for s, tw, to, vw, vo in rows:
        print(
            f"{s:5d} | {tw:.4f} / {to:.4f} ({tw / to:.3f}) | {vw:.4f} / {vo:.4f} ({vw / vo:.3f})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
