"""A figure of the paper's Fig. 5 kind: rows of models on the same test windows.

Each row is one model's prediction of one window over the same frames (the last observed one,
then evenly spaced predicted ones): observed human black, ground truth green, a few samples in
colours, the robot grey, in the data's frame (robot base, metres, z up). The rows of a window
share their axes limits, so the models compare at a glance; the first row of a window is
usually the predictor alone (SwiftDiff) and the next the same draws refined (PrediFlow), as in
the paper. One legend, below the panels and outside them, names the colours.

``python -m prediflow.viz RUN [RUN ...] --figure [PNG]`` writes it (:mod:`prediflow.viz.__main__`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from prediflow.viz.animate import (
    GT_COLOR,
    OBS_COLOR,
    ROBOT_COLOR,
    SAMPLE_COLORS,
    Scene,
    cube_limits,
    draw_frame,
    output_file,
    strip_frames,
)
from prediflow.viz.windows import WindowPrediction


def _legend_handles(n_samples: int) -> list[Line2D]:
    """Proxy lines for the figure legend: observed, truth, each sample colour, robot."""
    handles = [
        Line2D([], [], color=OBS_COLOR, lw=2.0, label="observed human"),
        Line2D([], [], color=GT_COLOR, lw=2.0, label="ground truth"),
    ]
    for i in range(n_samples):
        color = SAMPLE_COLORS[i % len(SAMPLE_COLORS)]
        handles.append(Line2D([], [], color=color, lw=1.5, alpha=0.7, label=f"sample {i + 1}"))
    handles.append(Line2D([], [], color=ROBOT_COLOR, lw=3.0, label="robot"))
    return handles


def comparison_figure(
    rows: Sequence[tuple[str, WindowPrediction]],
    parents: Sequence[int],
    robot_links: Sequence[tuple[int, int]] | None,
    fps: float,
    n_frames: int = 4,
    n_shown: int = 5,
    size: float = 2.6,
    title: str | None = None,
) -> Figure:
    """Rows of (model, window) predictions, ``n_frames`` 3D panels each.

    Args:
        rows: ``(row label, prediction)``; rows of one window (same ``index``) share limits.
        parents: J parent indices of the skeleton.
        robot_links: (a, b) robot keypoint pairs drawn as links, or None (points only).
        fps: the data's frame rate (panel titles give the time from the last observed frame).
        n_frames: panels per row (>= 1).
        n_shown: samples drawn per row.
        size: panel side in inches.
        title: figure title.

    Returns:
        The figure: ``len(rows) * n_frames`` 3D axes and one legend below them.

    Raises:
        ValueError: no rows, ``n_frames < 1``, or inconsistent shapes.
    """
    if not rows:
        raise ValueError("comparison_figure needs at least one row")
    scenes = [
        Scene(p.human_obs, parents, p.truth, p.samples, p.robot, robot_links, n_shown)
        for _, p in rows
    ]
    # One cube per window, holding every row's points.
    points: dict[int, list[np.ndarray]] = {}
    for (_, pred), scene in zip(rows, scenes, strict=True):
        points.setdefault(pred.index, []).append(scene.points())
    limits = {i: cube_limits(np.concatenate(p)) for i, p in points.items()}
    fig = Figure(figsize=(size * n_frames + 0.4, size * len(rows) + 0.9), layout="constrained")
    subfigs = fig.subfigures(len(rows), 1, squeeze=False)[:, 0]
    for subfig, (label, pred), scene in zip(subfigs, rows, scenes, strict=True):
        ade = pred.ade()
        subfig.suptitle(
            f"{label}: ADE best {ade.min():.3f} m, median {np.median(ade):.3f} m "
            f"({min(n_shown, len(pred.samples))} of {len(pred.samples)} samples drawn)",
            fontsize=9,
            x=0.02,
            ha="left",
        )
        axes = subfig.subplots(1, n_frames, subplot_kw={"projection": "3d"}, squeeze=False)[0]
        for ax, t in zip(axes, strip_frames(scene, n_frames), strict=True):
            draw_frame(ax, scene, t, fps, limits[pred.index])
    n_samples = max(min(n_shown, len(p.samples)) for _, p in rows)
    handles = _legend_handles(n_samples)
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncols=len(handles),
        fontsize=8,
        frameon=False,
    )
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def write_comparison_figure(
    rows: Sequence[tuple[str, WindowPrediction]],
    parents: Sequence[int],
    robot_links: Sequence[tuple[int, int]] | None,
    fps: float,
    out_path: str | Path,
    dpi: int = 110,
    **kwargs: object,
) -> Path:
    """Write :func:`comparison_figure` as a PNG (the folder is made); return its path."""
    fig = comparison_figure(rows, parents, robot_links, fps, **kwargs)  # type: ignore[arg-type]
    out_path = output_file(out_path)
    fig.savefig(out_path, dpi=dpi)
    return out_path
