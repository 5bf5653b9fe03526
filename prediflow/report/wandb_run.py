"""W&B runs worth opening: val curves against the epoch, the final tables, sample animations.

:class:`WandbRunLogger` (``conf/logger/wandb.yaml``) is Lightning's ``WandbLogger`` plus two
things. Every per-epoch key (``val/*``, ``*_epoch``) is declared with ``epoch`` as its x axis
(``wandb.define_metric``), so W&B draws the validation curves per epoch rather than per
optimiser step. And it carries the media settings that :func:`log_run_results` reads at the
end of a ``train.py`` / ``pretrain.py`` / ``evaluate.py`` run. That function logs:

- ``results/test`` and ``results/val`` (``results/ood`` with an ``ood`` split, and
  ``results/all`` of an ``evaluate.py splits=[all]``): the results table of ``metrics.json`` as
  ``wandb.Table`` s, one row for the model and one per baseline (the rows the run prints at
  its end), with ADE / FDE / MPJPE / MMADE / MMFDE best / median / worst, APD, energy score,
  coverage and penetration rate;
- ``results/horizons`` (best / median / worst per metric and horizon, every row),
  ``results/events`` (the model's per-event-type errors) and ``results/timing``;
- with ``media`` (default true): ``media_windows`` representative test windows
  (:func:`prediflow.viz.windows.pick_windows`), each drawn with ``media_samples`` samples by the
  GIF writer of :mod:`prediflow.viz` as ``media/<window>`` (``wandb.Video``, a GIF) and its
  snapshot strip as ``media/<window>_strip`` (``wandb.Image``). The files are also left in
  ``<run>/viz/``, where ``python -m prediflow.report`` links them.

Nothing here runs without a W&B logger (``logger=csv``, ``logger=none``), and a failure to
draw media is logged as a warning: the run's results are written before.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lightning.pytorch.loggers import WandbLogger
from lightning.pytorch.utilities import rank_zero_only

from prediflow.report.summary import metric_blocks

log = logging.getLogger(__name__)

# (metrics.json key, column) of the results tables, in order; a column no row has is dropped.
RESULT_COLUMNS = (
    *((f"ade_{p}", f"ADE {p} (m)") for p in ("best", "median", "worst")),
    *((f"fde_{p}", f"FDE {p} (m)") for p in ("best", "median", "worst")),
    *((f"mpjpe_{p}", f"MPJPE {p} (m)") for p in ("best", "median", "worst")),
    *((f"mmade_{p}", f"MMADE {p} (m)") for p in ("best", "median", "worst")),
    *((f"mmfde_{p}", f"MMFDE {p} (m)") for p in ("best", "median", "worst")),
    ("apd", "APD (m)"),
    ("energy_score", "energy score (m)"),
    ("coverage", "coverage"),
    ("penetration_rate", "penetration rate"),
)
TIMING_COLUMNS = ("predictor_s", "refiner_s", "total_s", "total_std_s", "n", "m", "device")


def _is_epoch_key(key: str) -> bool:
    """Keys logged once per epoch: the validation metrics and Lightning's ``*_epoch`` means."""
    return key.startswith("val/") or key.endswith("_epoch")


@dataclass(frozen=True)
class MediaSettings:
    """What :func:`log_run_results` draws (see :class:`WandbRunLogger`)."""

    enabled: bool = True
    windows: int = 2
    samples: int = 3
    every: int = 10


class WandbRunLogger(WandbLogger):
    """Lightning's ``WandbLogger`` with per-epoch val curves and end-of-run media settings.

    Args:
        *args: passed to ``WandbLogger``.
        media: log sample animations of test windows at the end of the run.
        media_windows: how many test windows.
        media_samples: samples drawn per window (N; M and the aggregation are the run's).
        media_every: the GIF shows every k-th frame (it plays in real time).
        **kwargs: passed to ``WandbLogger`` (``save_dir``, ``project``, ``offline``, ...).
    """

    def __init__(
        self,
        *args: Any,
        media: bool = True,
        media_windows: int = 2,
        media_samples: int = 3,
        media_every: int = 10,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.media = MediaSettings(
            bool(media), int(media_windows), int(media_samples), int(media_every)
        )
        self._epoch_keys: set[str] = set()

    @rank_zero_only
    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        """Declare new per-epoch keys with ``epoch`` as their x axis, then log as Lightning."""
        new = sorted(k for k in metrics if _is_epoch_key(k) and k not in self._epoch_keys)
        # Exact names, not a "val/*" glob: Lightning declares a "*" glob of its own (x =
        # trainer/global_step), and an exact definition takes precedence over any glob.
        for key in new:
            self.experiment.define_metric(key, step_metric="epoch")
        self._epoch_keys.update(new)
        super().log_metrics(dict(metrics), step)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def results_table(
    metrics: Mapping[str, Any], split: str = "test"
) -> tuple[list[str], list[list[Any]]] | None:
    """``(columns, rows)`` of the model's and baselines' results on ``split``, or None."""
    blocks = metric_blocks(metrics, split)
    if not blocks:
        return None
    keys = [
        (k, c) for k, c in RESULT_COLUMNS if any(_number(b.get(k)) is not None for _, b in blocks)
    ]
    rows = [[label, *(_number(b.get(k)) for k, _ in keys)] for label, b in blocks]
    return ["model", *(c for _, c in keys)], rows


def horizon_table(
    metrics: Mapping[str, Any], split: str = "test"
) -> tuple[list[str], list[list[Any]]] | None:
    """``(columns, rows)``: best / median / worst per model, metric and horizon, or None."""
    from prediflow.report.breakdowns import HORIZON_RE

    rows = []
    for label, block in metric_blocks(metrics, split):
        found: dict[tuple[str, float], dict[str, float | None]] = {}
        for key, value in block.items():
            m = HORIZON_RE.match(str(key))
            if m:
                found.setdefault((m["metric"], float(m["h"])), {})[m["part"]] = _number(value)
        for (metric, h), parts in sorted(found.items()):
            rows.append([label, metric, h, *(parts.get(p) for p in ("best", "median", "worst"))])
    if not rows:
        return None
    return ["model", "metric", "horizon (s)", "best (m)", "median (m)", "worst (m)"], rows


def events_table(
    metrics: Mapping[str, Any], split: str = "test"
) -> tuple[list[str], list[list[Any]]] | None:
    """``(columns, rows)``: the model's ADE / FDE median per event type, or None."""
    block = metrics.get(split)
    if not isinstance(block, Mapping):
        return None
    events = sorted(
        {k.split("/")[1] for k in block if k.startswith("group/") and k.count("/") == 2}
    )
    if not events:
        return None
    keys = ("ade_median", "fde_median", "ade_worst")
    rows = [[e, *(_number(block.get(f"group/{e}/{k}")) for k in keys)] for e in events]
    return ["event", "ADE median (m)", "FDE median (m)", "ADE worst (m)"], rows


def timing_table(metrics: Mapping[str, Any]) -> tuple[list[str], list[list[Any]]] | None:
    """``(columns, [row])`` of the inference timing block, or None."""
    timing = metrics.get("timing")
    if not isinstance(timing, Mapping):
        return None
    keys = [k for k in TIMING_COLUMNS if k in timing]
    if not keys:
        return None
    return keys, [[timing[k] if k in ("device", "n", "m") else _number(timing[k]) for k in keys]]


def results_tables(metrics: Mapping[str, Any]) -> dict[str, tuple[list[str], list[list[Any]]]]:
    """Every table :func:`log_run_results` logs, ``results/<name> -> (columns, rows)``."""
    tables = {
        "results/test": results_table(metrics, "test"),
        "results/val": results_table(metrics, "val"),
        "results/ood": results_table(metrics, "ood"),  # eval.splits with ood
        "results/all": results_table(metrics, "all"),  # evaluate.py splits=[all]
        "results/horizons": horizon_table(metrics, "test"),
        "results/events": events_table(metrics, "test"),
        "results/timing": timing_table(metrics),
    }
    return {k: v for k, v in tables.items() if v is not None}


def wandb_loggers(loggers: Sequence[Any]) -> list[WandbLogger]:
    """The W&B loggers among ``loggers``."""
    return [lg for lg in loggers if isinstance(lg, WandbLogger)]


def draw_media(
    model: Any,
    dm: Any,
    out_dir: Path,
    settings: MediaSettings,
    m: int,
    agg: str,
    seed: int = 0,
    split: str = "test",
) -> list[tuple[str, Path, Path, str]]:
    """Predict and draw ``settings.windows`` windows of ``split``: GIF and PNG strip each.

    Returns:
        ``(stem, gif, png, caption)`` per window.
    """
    import numpy as np
    import torch

    from prediflow.viz.windows import draw_window, pick_windows, predict_window

    ds = dm.eval_dataset(split)
    if len(ds) == 0 or settings.windows < 1:
        return []
    groups = dm.groups(split) if hasattr(dm, "groups") else None
    device = next(model.parameters()).device
    gen = torch.Generator(device=device).manual_seed(int(seed))
    out = []
    for i in pick_windows(groups, len(ds), settings.windows):
        item = ds[i]
        label = None if groups is None else groups[i]
        pred = predict_window(model, item, label, settings.samples, m, agg, generator=gen)
        parents = ds.trials[int(item["trial"])].skeleton.parents
        png, gif = draw_window(
            pred,
            parents,
            dm.robot_links,
            out_dir,
            split,
            dm.fps,
            n_shown=settings.samples,
            n_frames=4,
            gif=True,
            gif_every=max(1, int(settings.every)),
        )
        ade = pred.ade()
        what = f"{split} window {pred.index}" + (f" ({pred.label})" if pred.label else "")
        caption = (
            f"{what}: observed black, truth green, {len(pred.samples)} samples in colour, "
            f"robot grey; ADE best {ade.min():.3f} m, median {np.median(ade):.3f} m"
        )
        out.append((gif.stem, gif, png, caption))
    return out


def log_run_results(
    loggers: Sequence[Any],
    metrics: Mapping[str, Any],
    model: Any = None,
    dm: Any = None,
    out_dir: str | Path | None = None,
    m: int = 1,
    agg: str = "mean",
    seed: int = 0,
) -> dict[str, Any]:
    """Log the final tables (and media) of a finished run to its W&B loggers.

    Args:
        loggers: the run's loggers; without a W&B logger nothing happens.
        metrics: the run's ``metrics.json`` content.
        model: the evaluated :class:`~prediflow.pipeline.PrediFlow` (None: no media).
        dm: its set-up data module (None: no media).
        out_dir: the run directory (the media files go to ``<out_dir>/viz``; None: no media).
        m, agg: M residuals and the aggregation the media samples are drawn with.
        seed: seed of the media samples.

    Returns:
        What was logged, ``key -> wandb object`` (empty without a W&B logger).
    """
    runs = wandb_loggers(loggers)
    if not runs or rank_zero_only.rank != 0:
        return {}
    import wandb

    payload: dict[str, Any] = {
        key: wandb.Table(columns=cols, data=rows)
        for key, (cols, rows) in results_tables(metrics).items()
    }
    settings = getattr(runs[0], "media", MediaSettings(enabled=False))
    drawable = model is not None and dm is not None and out_dir is not None
    if settings.enabled and drawable and "test" in metrics:
        try:
            media = draw_media(model, dm, Path(out_dir) / "viz", settings, m, agg, seed)
        except Exception as err:  # the results are on disk already: never fail the run here
            log.warning("W&B media skipped: %s: %s", type(err).__name__, err)
            media = []
        for stem, gif, png, caption in media:
            payload[f"media/{stem}"] = wandb.Video(str(gif), caption=caption, format="gif")
            payload[f"media/{stem}_strip"] = wandb.Image(str(png), caption=caption)
    if not payload:  # e.g. a fast_dev_run: no results
        return {}
    for lg in runs:
        lg.experiment.log(payload)
    log.info("W&B: logged %s", ", ".join(sorted(payload)))
    return payload
