"""The results table printed at the end of every run: ``format_summary(metrics, files)``.

``metrics`` is the dict a run writes to ``metrics.json`` (``tasks/train.py``,
``tasks/evaluate.py``, ``tasks/pretrain.py``; format in :mod:`prediflow.report.schema`). One
row goes to the model and one to each baseline present (predictor alone, its sample mean, the
shrunk samples, the held pose, the kNN reference), with ADE and FDE best / median / worst and
APD, the paper's whole-pose L2 norms in metres (not per-joint errors), and, when the run
reports it, the per-joint MPJPE best / median / worst in metres next to ADE. Then come the
inference time, the evaluation device, the wall time, the convergence verdict and the run's
files. Everything is plain text, so it reads the same in a terminal, in a redirected log and in
CI::

    results on test (N=4, M=2): SwiftDiff + PrediFlow
    model                  ADE b / m / w (whole-pose L2, m)  MPJPE b / m / w (m)    ...
    SwiftDiff + PrediFlow  0.188 / 0.219 / 0.253             0.035 / 0.041 / 0.047  ...
    ...
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from prediflow.report.runs import predictor_name, run_name
from prediflow.report.schema import METRICS_FILE

# Baselines of metrics.json["baselines"] in table order, with their row labels.
BASELINES = (
    ("predictor", "{predictor} alone"),
    ("sample_mean", "{predictor} sample mean"),
    ("shrink", "{predictor} shrunk to mean"),
    ("last_frame", "held pose (last frame)"),
    ("knn", "kNN reference"),
    ("knn_mean", "kNN reference mean"),
)
PARTS = ("best", "median", "worst")
COLUMNS = (
    "ADE b / m / w (whole-pose L2, m)",
    "FDE b / m / w (whole-pose L2, m)",
    "APD (whole-pose L2, m)",
)
# With MPJPE (metrics.json files written before it have none): next to ADE.
MPJPE_COLUMN = "MPJPE b / m / w (m)"


def format_duration(seconds: float | None) -> str:
    """Seconds as ``"42 s"``, ``"3:07"`` (m:ss) or ``"2:03:07"`` (h:mm:ss); ``"?"`` if unknown."""
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        return "?"
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def _num(value: Any, fmt: str = "{:.3f}") -> str:
    """A metric value, or ``"-"`` for missing / null / non-finite ones."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return "-"
    return fmt.format(value)


def _triple(block: Mapping[str, Any], metric: str) -> str:
    """``"0.188 / 0.219 / 0.253"`` for ``<metric>_best / _median / _worst``."""
    return " / ".join(_num(block.get(f"{metric}_{part}")) for part in PARTS)


def metric_blocks(
    metrics: Mapping[str, Any], split: str = "test"
) -> list[tuple[str, Mapping[str, Any]]]:
    """``(row label, metrics block)`` of the model, then of each baseline present.

    Args:
        metrics: a run's ``metrics.json`` content.
        split: ``"test"`` or ``"val"``. Test baselines sit at the top of each
            ``baselines.<name>`` block and val ones under its ``val`` key.

    Returns:
        One entry per block present, the model's first. A predictor-only run
        (``config.refiner == "none"``) has no separate "predictor alone" entry.
    """
    config = metrics.get("config") or {}
    blocks: list[tuple[str, Mapping[str, Any]]] = []
    main = metrics.get(split)
    if isinstance(main, Mapping):
        blocks.append((run_name(config), main))
    refined = str(config.get("refiner") or "none") != "none"
    predictor = predictor_name(config)
    for key, label in BASELINES:
        block = (metrics.get("baselines") or {}).get(key)
        if isinstance(block, Mapping) and split != "test":
            block = block.get(split)
        if not isinstance(block, Mapping) or (key == "predictor" and not refined):
            continue
        label = label.format(predictor=predictor)
        if key == "shrink" and block.get("shrink_factor") is not None:
            label += f" (λ={block['shrink_factor']:g})"
        if key == "knn" and block.get("k") is not None:
            label += f" (K={block['k']})"
        blocks.append((label, block))
    return blocks


def metric_rows(metrics: Mapping[str, Any], split: str = "test") -> list[tuple[str, ...]]:
    """``(label, ADE b/m/w, FDE b/m/w, APD)`` rows: the model first, then each baseline.

    When any of the blocks has ``mpjpe_*`` keys, every row is ``(label, ADE b/m/w, MPJPE
    b/m/w, FDE b/m/w, APD)`` instead (``"-"`` where a block lacks them).

    Args:
        metrics: a run's ``metrics.json`` content.
        split: ``"test"`` or ``"val"`` (see :func:`metric_blocks`).

    Returns:
        One row per block of :func:`metric_blocks`.
    """
    blocks = metric_blocks(metrics, split)
    with_mpjpe = any(f"mpjpe_{p}" in block for _, block in blocks for p in PARTS)
    rows = []
    for label, block in blocks:
        mpjpe = (_triple(block, "mpjpe"),) if with_mpjpe else ()
        rows.append(
            (label, _triple(block, "ade"), *mpjpe, _triple(block, "fde"), _num(block.get("apd")))
        )
    return rows


def _table(rows: Sequence[tuple[str, ...]]) -> list[str]:
    """Left-aligned plain-text columns, two spaces apart."""
    columns = COLUMNS
    if len(rows[0]) > 1 + len(COLUMNS):  # metric_rows added the MPJPE column
        columns = (COLUMNS[0], MPJPE_COLUMN, *COLUMNS[1:])
    table = [("model", *columns), *rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in table]


def timing_line(timing: Mapping[str, Any]) -> str | None:
    """``"inference 97.1 ms per observation (predictor 5.2 ms, refiner 90.1 ms) on <device>"``."""
    total = timing.get("total_s")
    if not isinstance(total, int | float):
        return None
    parts = [
        f"{k} {_num(1e3 * timing[f'{k}_s'], '{:.1f}')} ms"
        for k in ("predictor", "refiner")
        if isinstance(timing.get(f"{k}_s"), int | float)
    ]
    counts = ", ".join(f"{k.upper()}={timing[k]}" for k in ("n", "m") if k in timing)
    line = f"inference {1e3 * total:.1f} ms per observation"
    inner = ", ".join([*parts, *([counts] if counts else [])])
    line += f" ({inner})" if inner else ""
    line += f"; 60 Hz budget 16.7 ms: {'fits' if total <= 1 / 60 else 'does not fit'}"
    if timing.get("device"):
        line += f"; timed on {timing['device']}"
    return line


def convergence_line(conv: Mapping[str, Any]) -> str:
    """``"convergence (val/ade_median): plateau from step 576"`` or why not."""
    metric = conv.get("metric", "val curve")
    if conv.get("plateau"):
        return f"convergence ({metric}): plateau from step {conv.get('plateau_step')}"
    reason = conv.get("reason")
    return f"convergence ({metric}): no plateau" + (f" ({reason})" if reason else "")


def format_summary(
    metrics: Mapping[str, Any], files: Sequence[tuple[str, str]] = (), split: str = "test"
) -> str:
    """Format a run's metrics as a compact plain-text report.

    Args:
        metrics: the ``metrics.json`` content of a train, pretrain or evaluate run.
        files: ``(what, path)`` pairs listed at the end (see :func:`run_files`).
        split: the split whose numbers are shown (``"val"``, ``"ood"``, then ``"all"``, if it is
            absent).

    Returns:
        Several lines without a trailing newline.
    """
    config = metrics.get("config") or {}
    if split not in metrics:  # e.g. a cross-data evaluation of splits=[all]
        split = next((s for s in ("val", "ood", "all") if s in metrics), split)
    lines: list[str] = []
    if metrics.get("fast_dev_run"):
        lines.append(f"fast_dev_run of {run_name(config)}: trained one batch, no evaluation")
    else:
        # M (residuals per coarse sample) means nothing for a predictor-only run.
        keys = ("n", "m") if str(config.get("refiner") or "none") != "none" else ("n",)
        counts = ", ".join(f"{k.upper()}={config[k]}" for k in keys if k in config)
        lines.append(
            f"results on {split}" + (f" ({counts})" if counts else "") + f": {run_name(config)}"
        )
        rows = metric_rows(metrics, split)
        lines += _table(rows) if rows else [f"(no {split} metrics)"]
        timing = timing_line(metrics.get("timing") or {})
        if timing:
            lines.append(timing)
        data = metrics.get("data")
        if (
            isinstance(data, Mapping)
            and data.get("same_as_training") is False
            and data.get("note")
        ):
            lines.append(str(data["note"]))
    facts = []
    if config.get("device"):
        facts.append(f"evaluated on {config['device']}")
    if isinstance(metrics.get("wall_s"), int | float):
        facts.append(f"wall time {format_duration(metrics['wall_s'])}")
    if isinstance(metrics.get("alpha"), int | float):
        facts.append(f"alpha {metrics['alpha']:.4g}")
    if facts:
        lines.append("; ".join(facts))
    if isinstance(metrics.get("convergence"), Mapping):
        lines.append(convergence_line(metrics["convergence"]))
    if files:
        width = max(len(what) for what, _ in files)
        lines.append("files:")
        lines += [f"  {what.ljust(width)}  {path}" for what, path in files]
    return "\n".join(lines)


# What a run folder may hold, in listing order (the first existing path of each entry).
RUN_FILES = (
    ("metrics", (METRICS_FILE,)),
    ("model file", ("checkpoints/prediflow.pt", "checkpoints/predictor.pt")),
    ("resume state", ("checkpoints/last.ckpt",)),
    ("CSV log", ("csv/metrics.csv",)),
    ("W&B (offline)", ("wandb",)),
    ("config", (".hydra/config.yaml",)),
)


def run_files(out_dir: str | Path) -> list[tuple[str, str]]:
    """``(what, path)`` of the files a run left in ``out_dir`` (only those that exist).

    Also lists the run's Hydra log (``<task>.log``) and ``report.md`` if present.
    """
    out_dir = Path(out_dir)
    found = []
    for what, candidates in RUN_FILES:
        path = next((out_dir / c for c in candidates if (out_dir / c).exists()), None)
        if path is not None:
            found.append((what, str(path)))
    found += [("log", str(p)) for p in sorted(out_dir.glob("*.log"))]
    return found
