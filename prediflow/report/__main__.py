"""Command line: ``python -m prediflow.report <multirun dir> [--out DIR] [--format md,tex,csv]``.

Writes ``tables.md`` / ``tables.tex`` / ``tables.csv`` (the formats asked for) and ``horizon.png``
into ``--out`` (default: the run directory) and prints the Markdown tables to stdout.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from prediflow.report.runs import MetricsFileError, group_runs, load_runs
from prediflow.report.tables import build_tables, to_csv, to_latex, to_markdown

log = logging.getLogger("prediflow.report")

RENDERERS = {"md": to_markdown, "tex": to_latex, "csv": to_csv}


def _bool(text: str) -> bool:
    if text.lower() in {"true", "1", "yes"}:
        return True
    if text.lower() in {"false", "0", "no"}:
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse the command line."""
    p = argparse.ArgumentParser(
        prog="python -m prediflow.report", description=__doc__.split("\n")[0]
    )
    p.add_argument(
        "root", type=Path, help="multirun (or single run) directory with metrics.json files"
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default: root)")
    p.add_argument("--format", default="md,tex,csv", help="comma list of md, tex, csv")
    p.add_argument("--split", default="test", choices=("test", "val"))
    p.add_argument(
        "--skip-unfinished",
        action="store_true",
        help="warn about and skip unreadable or partial metrics.json files",
    )
    p.add_argument("--refiner", default="flow", help="Table I refiner (default flow)")
    p.add_argument(
        "--robot-cond", type=_bool, default=True, help="Table I robot_cond (default true)"
    )
    p.add_argument("--agg", default="mean", choices=("mean", "all"), help="Table I aggregation")
    p.add_argument("--no-plot", action="store_true", help="do not write horizon.png")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Build the report; return the exit status (0 ok, 2 bad input)."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    unknown = sorted(set(formats) - set(RENDERERS))
    if unknown:
        log.error("unknown --format %s (choose from md, tex, csv)", ",".join(unknown))
        return 2
    try:
        runs = load_runs(args.root, skip_unfinished=args.skip_unfinished)
    except (FileNotFoundError, MetricsFileError) as err:
        log.error("%s", err)
        return 2
    if not runs:
        log.error("no metrics.json under %s", args.root)
        return 2
    groups = group_runs(runs)
    log.info("%d runs in %d configurations under %s", len(runs), len(groups), args.root)
    items = build_tables(groups, args.split, args.refiner, args.robot_cond, args.agg)
    out = args.out or (args.root if args.root.is_dir() else args.root.parent)
    out.mkdir(parents=True, exist_ok=True)
    for fmt in formats:
        path = out / f"tables.{fmt}"
        path.write_text(RENDERERS[fmt](items))
        log.info("wrote %s", path)
    if not args.no_plot:
        from prediflow.report.plots import plot_horizon  # matplotlib only when plotting

        png = plot_horizon(groups, out / "horizon.png", split=args.split)
        if png is not None:
            log.info("wrote %s", png)
    sys.stdout.write(to_markdown(items))
    return 0


if __name__ == "__main__":
    sys.exit(main())
