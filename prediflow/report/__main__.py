"""Command line: ``python -m prediflow.report <multirun dir> [--out DIR] [--format md,tex,csv]``.

Writes ``tables.md`` / ``tables.tex`` / ``tables.csv`` (the formats asked for), ``horizon.png`` and
``learning_curves.png`` (every run's validation curve from its CSV log) into ``--out`` (default:
the run directory); ``tables.md`` ends with links to the pictures ``python -m prediflow.viz``
left in the runs' ``viz/`` folders. It prints the Markdown tables to stdout and one convergence
line per run to the log (stderr). With ``--readme FILE`` the Markdown tables also replace the
block between ``<!-- report:begin -->`` and ``<!-- report:end -->`` in FILE (e.g. README.md),
with the command that produced them.

A sweep dir of ``hydra/sweeper=optuna`` (its ``optimization_results.yaml`` names the study; or
``--study-storage URL --study-name NAME``) also gets ``study.md`` and ``study.png`` (objective
vs α per depth, parameter importances, best trial) or ``pareto.png`` (the Pareto front of a
multi-objective study); see :mod:`prediflow.report.study`. A study without finished runs'
``metrics.json`` is still rendered.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from prediflow.report.curves import learning_curves, verdict_line
from prediflow.report.pictures import pictures_markdown, run_pictures
from prediflow.report.render import to_csv, to_latex, to_markdown
from prediflow.report.runs import RunGroup, group_runs, load_runs
from prediflow.report.schema import MetricsFileError
from prediflow.report.study import write_study_report
from prediflow.report.study_source import StudyError, find_study
from prediflow.report.tables import build_tables

log = logging.getLogger("prediflow.report")

BEGIN, END = "<!-- report:begin -->", "<!-- report:end -->"

RENDERERS = {"md": to_markdown, "tex": to_latex, "csv": to_csv}


def _bool(text: str) -> bool:
    if text.lower() in {"true", "1", "yes"}:
        return True
    if text.lower() in {"false", "0", "no"}:
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def replace_block(text: str, body: str) -> str:
    """Replace what lies between the ``BEGIN`` and ``END`` markers of ``text`` by ``body``.

    Raises:
        ValueError: when the markers are missing, repeated or out of order.
    """
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"expected exactly one {BEGIN} ... {END} block")
    head, rest = text.split(BEGIN)
    _, tail = rest.split(END)
    return f"{head}{BEGIN}\n{body.rstrip()}\n{END}{tail}"


def report_convergence(groups: Sequence[RunGroup], png: Path | None) -> Path | None:
    """Log one convergence line per run and, unless ``png`` is None, plot the learning curves.

    Returns:
        The PNG written, or None.
    """
    entries = learning_curves(groups)
    for entry in entries:
        log.info("convergence: %s", verdict_line(entry.label, entry.verdict))
    if png is None:
        return None
    from prediflow.report.plots import plot_learning_curves  # matplotlib only when plotting

    written = plot_learning_curves(entries, png)
    if written is not None:
        log.info("wrote %s", written)
    return written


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
    p.add_argument("--split", default="test", choices=("test", "val", "ood"))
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
    p.add_argument(
        "--no-plot", action="store_true", help="do not write horizon.png or learning_curves.png"
    )
    p.add_argument(
        "--study-storage",
        default=None,
        help="Optuna storage URL of the sweep's study (default: optimization_results.yaml)",
    )
    p.add_argument("--study-name", default=None, help="the study's name in that storage")
    p.add_argument(
        "--readme",
        type=Path,
        default=None,
        help="also write the Markdown tables into this file's report:begin/end block",
    )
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
    out = args.out or (args.root if args.root.is_dir() else args.root.parent)
    try:
        study = report_study(args, out)
    except StudyError as err:
        log.error("%s", err)
        return 2
    try:
        runs = load_runs(args.root, skip_unfinished=args.skip_unfinished)
    except (FileNotFoundError, MetricsFileError) as err:
        if study is not None and isinstance(err, FileNotFoundError):
            runs = []
        else:
            log.error("%s", err)
            return 2
    if not runs and study is not None:
        log.info("no metrics.json under %s: the study only", args.root)
        sys.stdout.write(study)
        return 0
    if not runs:
        log.error("no metrics.json under %s", args.root)
        return 2
    groups = group_runs(runs)
    log.info("%d runs in %d configurations under %s", len(runs), len(groups), args.root)
    items = build_tables(groups, args.split, args.refiner, args.robot_cond, args.agg)
    out.mkdir(parents=True, exist_ok=True)
    for fmt in formats:
        path = out / f"tables.{fmt}"
        text = RENDERERS[fmt](items)
        if fmt == "md":  # links relative to tables.md, so not in the README block or stdout
            pictures = pictures_markdown(run_pictures(groups), out)
            text += f"\n{pictures}" if pictures else ""
        path.write_text(text)
        log.info("wrote %s", path)
    if not args.no_plot:
        from prediflow.report.plots import plot_horizon, plot_rank_histogram  # matplotlib here

        for png in (
            plot_horizon(groups, out / "horizon.png", split=args.split),
            plot_rank_histogram(groups, out / "rank_histogram.png", split=args.split),
        ):
            if png is not None:
                log.info("wrote %s", png)
    report_convergence(groups, None if args.no_plot else out / "learning_curves.png")
    markdown = to_markdown(items)
    if args.readme is not None:
        command = "python -m prediflow.report " + " ".join(
            str(a) for a in (argv if argv is not None else sys.argv[1:])
        )
        body = f"Generated by `{command}`.\n\n{markdown}"
        try:
            args.readme.write_text(replace_block(args.readme.read_text(), body))
        except (OSError, ValueError) as err:
            log.error("%s: %s", args.readme, err)
            return 2
        log.info("updated %s", args.readme)
    sys.stdout.write(markdown)
    if study is not None:
        sys.stdout.write(f"\n{study}")
    return 0


def report_study(args: argparse.Namespace, out: Path) -> str | None:
    """Render the sweep's Optuna study into ``out``, if it has one; return its Markdown.

    Raises:
        StudyError: a study is named but cannot be read.
    """
    source = find_study(args.root, args.study_storage, args.study_name)
    if source is None:
        return None
    report = write_study_report(source, out, plot=not args.no_plot)
    for path in report.files:
        log.info("wrote %s", path)
    return report.markdown


if __name__ == "__main__":
    sys.exit(main())
