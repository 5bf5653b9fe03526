"""Pictures of a trained model's predictions on chosen or representative windows.

The back end of ``python -m prediflow.viz`` (:mod:`prediflow.viz.__main__`): find the model file
of a run, rebuild its data, pick windows (by index, or one per interaction of interest when the
data have event labels, else evenly spaced), predict them and draw each with
:func:`~prediflow.viz.animate.snapshot_strip` (PNG) and optionally
:func:`~prediflow.viz.animate.animate` (GIF). Everything is drawn in the data's frame, which for
the bundled datasets is the robot-base frame (metres, z up).

Window labels are those of the per-event evaluation (``group/<event>/...`` keys of
``metrics.json``): :meth:`~prediflow.data.datamodule.HRCDataModule.groups`, i.e.
:func:`~prediflow.data.events.window_group` of the predicted frames.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from prediflow.viz.animate import animate, snapshot_strip

log = logging.getLogger(__name__)

MODEL_FILE = "prediflow.pt"
#: Interactions drawn by default, in order: each entry is a list of acceptable window labels
#: (the first present wins), so one hand-over and one avoidance window are drawn.
REPRESENTATIVE = (("handover_r2h", "handover_h2r"), ("avoid",))


def resolve_model_file(path: str | Path) -> tuple[Path, Path]:
    """The model file and the run directory of ``path``.

    Args:
        path: a run directory (holding ``checkpoints/prediflow.pt`` or ``prediflow.pt``) or a
            model file.

    Returns:
        ``(model_file, run_dir)``; ``run_dir`` is the folder above ``checkpoints/`` when the file
        lies in one, else the file's folder.

    Raises:
        FileNotFoundError: nothing there, or a directory without a model file.
    """
    path = Path(path)
    if path.is_dir():
        for cand in (path / "checkpoints" / MODEL_FILE, path / MODEL_FILE):
            if cand.is_file():
                return cand, path
        raise FileNotFoundError(
            f"{path} holds no model file (looked for checkpoints/{MODEL_FILE} and {MODEL_FILE})"
        )
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such run directory or model file")
    run_dir = path.parent.parent if path.parent.name == "checkpoints" else path.parent
    return path, run_dir


def check_windows(indices: Sequence[int], n_windows: int, split: str) -> list[int]:
    """Validate window indices of a split.

    Raises:
        ValueError: an index outside ``[0, n_windows)``, naming the valid range.
    """
    bad = [i for i in indices if not 0 <= i < n_windows]
    if bad:
        raise ValueError(
            f"window {bad[0]} is out of range: the {split} split has {n_windows} windows "
            f"(indices 0 to {n_windows - 1})"
        )
    return list(dict.fromkeys(int(i) for i in indices))


def pick_windows(
    groups: Sequence[str] | None,
    n_windows: int,
    count: int = 2,
    wanted: Sequence[Sequence[str]] = REPRESENTATIVE,
) -> list[int]:
    """Choose ``count`` representative windows: one per wanted interaction, then evenly spaced.

    For each entry of ``wanted`` the middle window (in split order) of the first label present
    is taken, so a hand-over and an avoidance are shown when the data are labelled; the rest
    (all of them without labels) are evenly spaced over the split, skipping windows already
    chosen.

    Args:
        groups: the label of each of the ``n_windows`` windows, or None (unlabelled data).
        n_windows: windows in the split (>= 1).
        count: windows to return (at most ``n_windows``).
        wanted: acceptable labels per interaction, in order of preference.

    Returns:
        ``min(count, n_windows)`` distinct indices, interactions first.
    """
    if n_windows < 1:
        raise ValueError("the split has no windows")
    count = min(count, n_windows)
    chosen: list[int] = []
    for labels in wanted if groups is not None else ():
        for label in labels:
            hits = [i for i, g in enumerate(groups) if g == label]
            if hits:
                chosen.append(hits[len(hits) // 2])
                break
        if len(chosen) == count:
            return chosen
    # Evenly spaced fill: the centres of `count` equal parts, then the nearest free windows.
    for c in (np.arange(count) + 0.5) * n_windows / count:
        if len(chosen) == count:
            break
        free = [i for i in range(n_windows) if i not in chosen]
        chosen.append(min(free, key=lambda i: abs(i + 0.5 - c)))
    return chosen


@dataclass
class WindowPrediction:
    """One window's observation, truth and samples, numpy, metres.

    Attributes:
        index: position in the split.
        label: event group (``None`` for unlabelled data).
        human_obs: (T_o, J, 3) observed poses.
        truth: (T_p, J, 3) true future.
        samples: (S, T_p, J, 3) predicted futures.
        robot: (T, K, 3) robot/partner keypoints over the whole window, or None.
    """

    index: int
    label: str | None
    human_obs: np.ndarray
    truth: np.ndarray
    samples: np.ndarray
    robot: np.ndarray | None

    @classmethod
    def from_item(
        cls, item: dict[str, Any], label: str | None, t_obs: int, samples: torch.Tensor
    ) -> WindowPrediction:
        """The prediction of a dataset window item (see :func:`predict_window`) as numpy.

        Args:
            item: the dataset item (``human`` (T, J, 3), optional ``robot`` (T, K, 3), ``index``).
            label: the window's event group.
            t_obs: T_o, the observed frames (the rest of ``human`` is the truth).
            samples: (S, T_p, J, 3) predicted futures, any device.
        """
        human = item["human"]  # (T, J, 3)
        robot = item.get("robot")  # (T, K, 3) or None
        return cls(
            index=int(item["index"]),
            label=label,
            human_obs=human[:t_obs].numpy(),
            truth=human[t_obs:].numpy(),
            samples=samples.detach().cpu().numpy(),
            robot=None if robot is None else robot.numpy(),
        )

    def ade(self) -> np.ndarray:
        """(S,) ADE of each sample: flattened-pose L2 per frame, mean over frames (metres)."""
        diff = (self.samples - self.truth).reshape(*self.samples.shape[:2], -1)  # (S, T_p, 3J)
        return np.linalg.norm(diff, axis=-1).mean(axis=-1)


def predict_window(
    model: Any,
    item: dict[str, Any],
    label: str | None,
    n: int,
    m: int,
    agg: str,
    generator: torch.Generator | None = None,
) -> WindowPrediction:
    """Predict one window item of a :class:`~prediflow.data.datamodule.WindowDataset`.

    Args:
        model: a :class:`~prediflow.pipeline.PrediFlow`.
        item: the dataset item (``human`` (T, J, 3), optional ``robot`` (T, K, 3), ``index``).
        label: the window's event group.
        n, m, agg: N coarse samples, M residuals, aggregation (S = N, or N·M for ``all``).
        generator: RNG on the model's device.
    """
    t_obs = model.t_obs
    human = item["human"]  # (T, J, 3)
    robot = item.get("robot")  # (T, K, 3) or None
    obs_r = robot[:t_obs] if robot is not None and model.needs_robot else None
    samples = model.predict(human[:t_obs], obs_r, n=n, m=m, agg=agg, generator=generator)
    return WindowPrediction.from_item(item, label, t_obs, samples)


def predict_stages(
    model: Any,
    item: dict[str, Any],
    label: str | None,
    n: int,
    m: int,
    agg: str,
    generator: torch.Generator | None = None,
) -> tuple[WindowPrediction, WindowPrediction | None]:
    """The predictor's N coarse samples of one window and the refiner's output from them.

    Both come from one draw (:meth:`~prediflow.pipeline.PrediFlow.sample_dct`), so the second
    is the refinement of exactly the first, as in the paper's Fig. 5 (SwiftDiff vs PrediFlow).

    Args:
        model, item, label, n, m, agg, generator: as for :func:`predict_window`.

    Returns:
        ``(predictor alone, refined)``; ``refined`` is None for a model without a refiner.
    """
    t_obs = model.t_obs
    human = item["human"]  # (T, J, 3)
    robot = item.get("robot")  # (T, K, 3) or None
    obs_r = robot[None, :t_obs] if robot is not None and model.needs_robot else None
    with torch.inference_mode():
        y_init, y = model.sample_dct(human[None, :t_obs], obs_r, n, m, agg, generator)
        J = human.shape[1]
        coarse = model.decode_future(y_init, J)[0]  # (N, T_p, J, 3)
        refined = model.decode_future(y, J)[0] if model.refiner is not None else None
    alone = WindowPrediction.from_item(item, label, t_obs, coarse)
    if refined is None:
        return alone, None
    return alone, WindowPrediction.from_item(item, label, t_obs, refined)


def picture_stem(split: str, pred: WindowPrediction) -> str:
    """File name without suffix, e.g. ``test_w0007_handover_r2h``."""
    label = f"_{pred.label}" if pred.label else ""
    return f"{split}_w{pred.index:04d}{label}"


def draw_window(
    pred: WindowPrediction,
    parents: Sequence[int],
    robot_links: Sequence[tuple[int, int]] | None,
    out_dir: Path,
    split: str,
    fps: float,
    n_shown: int = 5,
    n_frames: int = 5,
    gif: bool = False,
    gif_every: int = 4,
) -> list[Path]:
    """Write the PNG strip (and the GIF) of one window into ``out_dir``.

    Args:
        pred: the window and its samples.
        parents: J parent indices of the skeleton; robot_links: (a, b) keypoint pairs or None.
        out_dir: output folder; split: its name (for the file name and title); fps: data rate.
        n_shown: samples drawn; n_frames: panels of the strip.
        gif: also write the animation; gif_every: its frame step.

    Returns:
        The files written: ``<stem>.png`` and, with ``gif``, ``<stem>.gif``.
    """
    ade = pred.ade()
    shown = min(n_shown, len(pred.samples))
    what = f"{split} window {pred.index}" + (f" ({pred.label})" if pred.label else "")
    title = (
        f"{what}: observed (black), truth (green), {shown} of {len(pred.samples)} samples; "
        f"ADE best {ade.min():.3f} m, median {np.median(ade):.3f} m"
    )
    scene = dict(
        human_obs=pred.human_obs,
        parents=parents,
        gt_future=pred.truth,
        samples=pred.samples,
        robot=pred.robot,
        robot_links=robot_links,
        max_samples=n_shown,
        fps=fps,
    )
    stem = out_dir / picture_stem(split, pred)
    png = stem.with_suffix(".png")
    written = [snapshot_strip(**scene, out_path=png, n_frames=n_frames, title=title)]
    if gif:
        written.append(
            animate(**scene, out_path=stem.with_suffix(".gif"), every=gif_every, title=what)
        )
    return written
