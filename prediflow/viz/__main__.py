"""Command line: ``python -m prediflow.viz RUN_DIR_OR_MODEL_FILE [--windows I ...] [--gif]``.

Draws a trained model's predictions on test windows: for each window a PNG strip (the last
observed frame, then evenly spaced predicted frames up to the last; observed human black, truth
green, a few samples in colours, the robot grey, in the robot-base frame) and, with ``--gif``,
an animation. Without ``--windows`` it picks representative windows: a hand-over and an
avoidance when the data have event labels (the groups of the per-event evaluation), else evenly
spaced ones. Files go to ``<run>/viz/`` (``--out DIR`` elsewhere), named
``<split>_w<index>_<event>.png``; ``python -m prediflow.report`` links them.

``--figure [PNG]`` also writes one figure of the paper's Fig. 5 kind
(:mod:`prediflow.viz.figure`, default ``<out>/<split>_comparison.png``): per window a row of the
predictor alone and a row of the same draws refined, then a row per further model given
(``python -m prediflow.viz RUN_A RUN_B --figure docs/fig.png``: models of the same data, e.g.
the runs of one table), all on the same windows and frames.

Exit status 0, or 2 on bad input (no model file, a window index out of range).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from prediflow.viz.figure import write_comparison_figure
from prediflow.viz.windows import (
    WindowPrediction,
    check_windows,
    draw_window,
    pick_windows,
    predict_stages,
    predict_window,
    resolve_model_file,
)

log = logging.getLogger("prediflow.viz")


def load_data(model_file: Path, cache_dir: str | Path) -> tuple[Any, dict[str, Any]]:
    """The set-up data module of the dataset the model file was trained on, and its config.

    The data config is rebuilt from this repository's ``conf/data`` as ``evaluate.py`` does
    (:func:`~prediflow.tasks.evaluate.eval_data_config`; here, in the command, because the
    drawing code of :mod:`prediflow.viz.windows` sits beneath the tasks). Data with another
    signature than the model's are drawn anyway, with a WARNING.
    """
    from hydra.utils import instantiate

    from prediflow.modelfile import load_model_file
    from prediflow.tasks.evaluate import eval_data_config

    blob = load_model_file(model_file)
    dm = instantiate(
        eval_data_config(blob["config"].get("data"), None, str(cache_dir), model_file)
    )
    dm.prepare_data()
    dm.setup()
    if dm.signature() != blob["data_signature"]:
        log.warning(
            "the data rebuilt for %s (signature %s) differ from its training data (%s)",
            model_file,
            dm.signature(),
            blob["data_signature"],
        )
    return dm, blob["config"]


def _indices(values: Sequence[str]) -> list[int]:
    """``["3,17", "5"]`` -> ``[3, 17, 5]``."""
    out = []
    for value in values:
        for part in value.split(","):
            if part.strip():
                try:
                    out.append(int(part))
                except ValueError as err:
                    raise argparse.ArgumentTypeError(
                        f"window indices are integers, got {part!r}"
                    ) from err
    return out


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse the command line."""
    p = argparse.ArgumentParser(prog="python -m prediflow.viz", description=__doc__.split("\n")[0])
    p.add_argument(
        "path",
        type=Path,
        nargs="+",
        help="a run directory or a model file (prediflow.pt); more of them: rows of --figure",
    )
    p.add_argument(
        "--windows", nargs="+", default=None, help="window indices of the split (3 17 or 3,17)"
    )
    p.add_argument("--count", type=int, default=2, help="windows picked without --windows")
    p.add_argument("--split", default="test", choices=("test", "val"))
    p.add_argument("--samples", type=int, default=5, help="N coarse samples drawn and shown")
    p.add_argument("--m", type=int, default=None, help="M residuals (default: the model's)")
    p.add_argument("--agg", default=None, choices=("mean", "all"), help="default: the model's")
    p.add_argument("--frames", type=int, default=5, help="panels per PNG strip")
    p.add_argument("--gif", action="store_true", help="also write a GIF per window")
    p.add_argument("--gif-every", type=int, default=4, help="draw every k-th frame in the GIF")
    p.add_argument(
        "--figure",
        nargs="?",
        const="",
        default=None,
        type=str,
        help="also write the comparison figure (default <out>/<split>_comparison.png)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="output folder (default: <run>/viz)")
    p.add_argument(
        "--cache-dir",
        default=os.environ.get("PREDIFLOW_CACHE", ".cache/prediflow"),
        help="dataset cache (as paths.cache_dir)",
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Draw the pictures; return the exit status (0 ok, 2 bad input)."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    from prediflow.pipeline import load_pipeline

    try:
        windows = None if args.windows is None else _indices(args.windows)
        if len(args.path) > 1 and args.figure is None:
            raise ValueError("several models are drawn side by side only with --figure")
        model_file, run_dir = resolve_model_file(args.path[0])
        if args.samples < 1 or args.count < 1:
            raise ValueError("--samples and --count must be >= 1")
        model = load_pipeline(model_file)
        dm, cfg = load_data(model_file, args.cache_dir)
        others = [other_model(path, dm) for path in args.path[1:]]
        ds = dm.eval_dataset(args.split)
        groups = dm.groups(args.split)
        if windows is None:
            windows = pick_windows(groups, len(ds), args.count)
        else:
            windows = check_windows(windows, len(ds), args.split)
    except (FileNotFoundError, ValueError, argparse.ArgumentTypeError) as err:
        log.error("%s", err)
        return 2
    m = int(args.m if args.m is not None else cfg.get("eval", {}).get("m", 1))
    agg = str(args.agg or cfg.get("agg", "mean"))
    out = args.out or run_dir / "viz"
    gen = torch.Generator().manual_seed(args.seed)
    rows: list[tuple[str, WindowPrediction]] = []
    fig_gen = torch.Generator().manual_seed(args.seed)
    for i in windows:
        item = ds[i]
        label = None if groups is None else groups[i]
        pred = predict_window(model, item, label, args.samples, m, agg, generator=gen)
        parents = ds.trials[int(item["trial"])].skeleton.parents
        if args.figure is not None:
            models = [(model, cfg, m, agg), *others]
            rows += figure_rows(args.split, item, label, models, args.samples, fig_gen)
        files = draw_window(
            pred,
            parents,
            dm.robot_links,
            out,
            args.split,
            dm.fps,
            n_shown=args.samples,
            n_frames=args.frames,
            gif=args.gif,
            gif_every=args.gif_every,
        )
        for f in files:
            log.info("wrote %s", f)
    if args.figure is not None:
        png = Path(args.figure) if args.figure else out / f"{args.split}_comparison.png"
        png = write_comparison_figure(
            rows, parents, dm.robot_links, dm.fps, png, n_frames=args.frames, n_shown=args.samples
        )
        log.info("wrote %s", png)
    return 0


def model_name(cfg: dict, agg: str) -> str:
    """The report's row name of a model file's config (``SwiftDiff + PrediFlow``)."""
    from prediflow.models.build import robot_conditioned
    from prediflow.report.runs import run_name

    refiner = str((cfg.get("refiner") or {}).get("name") or "none")
    summary = {
        "refiner": refiner,
        "robot_cond": robot_conditioned(cfg),
        "predictor": (cfg.get("predictor") or {}).get("name", "predictor"),
        "agg": agg,
    }
    return run_name(summary)


def other_model(path: Path, dm: object) -> tuple[object, dict, int, str]:
    """A further model of ``--figure``: ``(model, config, M, agg)``.

    Raises:
        ValueError: its data differ from the first model's (other windows would be drawn).
    """
    from prediflow.modelfile import load_model_file
    from prediflow.pipeline import load_pipeline

    model_file, _ = resolve_model_file(path)
    blob = load_model_file(model_file)
    if blob["data_signature"] != dm.signature():
        raise ValueError(
            f"{model_file} was trained on other data (signature {blob['data_signature']}) than "
            f"the first model ({dm.signature()}): the figure needs the same windows"
        )
    cfg = blob["config"]
    m = int(cfg.get("eval", {}).get("m", 1))
    return load_pipeline(model_file), cfg, m, str(cfg.get("agg", "mean"))


def figure_rows(
    split: str,
    item: dict,
    label: str | None,
    models: list[tuple[object, dict, int, str]],
    n: int,
    generator: torch.Generator,
) -> list[tuple[str, WindowPrediction]]:
    """One window's rows: the first model's predictor alone, then every model's output.

    Args:
        split: the split's name; item: the window; label: its event group.
        models: ``(model, config, M, agg)`` per model, the first one's predictor drawn alone.
        n: N samples per row; generator: their RNG.
    """
    what = f"{split} window {int(item['index'])}" + (f" ({label})" if label else "")
    rows = []
    for k, (model, cfg, m, agg) in enumerate(models):
        coarse, refined = predict_stages(model, item, label, n, m, agg, generator=generator)
        name = model_name(cfg, agg)
        if k == 0 and refined is not None:
            predictor = name.split(" + ")[0]
            rows.append((f"{what} · {predictor} alone", coarse))
        rows.append((f"{what} · {name}", coarse if refined is None else refined))
    return rows


if __name__ == "__main__":
    sys.exit(main())
