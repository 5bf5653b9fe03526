"""Skeleton + robot animation (GIF) and snapshot strips (PNG) of a prediction.

One scene shows the observed human (black), then, over the predicted frames, the ground truth
(green) and a few samples (translucent colours), with the robot drawn as grey links or points.
Coordinates are metres, z up (docs/design.md §1). Axes limits are fixed from all data and the box
aspect is equal, so motion is not distorted and every frame renders the same view.

Rendering uses ``matplotlib.figure.Figure`` directly (no pyplot global state); frames are
written with ``PillowWriter`` (Pillow ships with matplotlib). Artists are built once (one line
collection per skeleton) and updated per frame, and an animation has no layout engine (which
would draw every frame twice), which keeps rendering fast.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

OBS_COLOR = "black"
GT_COLOR = "tab:green"
ROBOT_COLOR = "tab:gray"
SAMPLE_COLORS = (
    "tab:blue",
    "tab:orange",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
)


def _array(x: Any, name: str, ndim: int, last: int | None = 3) -> np.ndarray | None:
    """Convert a numpy array or torch tensor to float numpy and check its rank."""
    if x is None:
        return None
    if hasattr(x, "detach"):  # torch tensor, without importing torch here
        x = x.detach().cpu().numpy()
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != ndim or (last is not None and arr.shape[-1] != last):
        dims = {3: "(T, J, 3)", 4: "(S, T_p, J, 3)"}[ndim]
        raise ValueError(f"{name} must have shape {dims}, got {tuple(arr.shape)}")
    return arr


def _bones(parents: Sequence[int], n_joints: int) -> list[tuple[int, int]]:
    if len(parents) != n_joints:
        raise ValueError(
            f"parents has {len(parents)} entries but the poses have {n_joints} joints"
        )
    return [(int(p), j) for j, p in enumerate(parents) if p >= 0]


def cube_limits(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) and half-width of a cube that holds every (P, 3) point, with a 5 % margin."""
    lo, hi = points.min(0), points.max(0)
    half = max(float((hi - lo).max()) / 2, 1e-3) * 1.05
    return (lo + hi) / 2, half


class Scene:
    """Inputs checked and laid out on one global timeline: observation, then prediction."""

    def __init__(
        self,
        human_obs: Any,
        parents: Sequence[int],
        gt_future: Any,
        samples: Any,
        robot: Any,
        robot_links: Sequence[tuple[int, int]] | None,
        max_samples: int,
    ) -> None:
        self.obs = _array(human_obs, "human_obs", 3)
        T_o, J, _ = self.obs.shape
        self.gt = _array(gt_future, "gt_future", 3)
        self.samples = _array(samples, "samples", 4)
        self.robot = _array(robot, "robot", 3)
        if self.samples is not None:
            self.samples = self.samples[:max_samples]  # (S', T_p, J, 3)
        for name, arr in (("gt_future", self.gt), ("samples", self.samples)):
            if arr is not None and arr.shape[-2] != J:
                raise ValueError(f"{name} has {arr.shape[-2]} joints, human_obs has {J}")
        lengths = {a.shape[-3] for a in (self.gt, self.samples) if a is not None}
        if len(lengths) > 1:
            raise ValueError(f"gt_future and samples disagree on T_p: {sorted(lengths)}")
        self.T_o = T_o
        self.T_p = lengths.pop() if lengths else 0
        self.bones = _bones(parents, J)
        K = 0 if self.robot is None else self.robot.shape[1]
        self.robot_links = [(int(a), int(b)) for a, b in (robot_links or [])]
        for a, b in self.robot_links:
            if not (0 <= a < K and 0 <= b < K):
                raise ValueError(f"robot link {(a, b)} out of range for K={K} keypoints")

    @property
    def n_frames(self) -> int:
        """T = T_o + T_p frames on the timeline."""
        return self.T_o + self.T_p

    def points(self) -> np.ndarray:
        """(P, 3) every point of the scene."""
        pts = [self.obs.reshape(-1, 3)]
        pts += [a.reshape(-1, 3) for a in (self.gt, self.samples, self.robot) if a is not None]
        return np.concatenate(pts)

    def limits(self) -> tuple[np.ndarray, float]:
        """Centre (3,) and half-width of a cube that holds every point."""
        return cube_limits(self.points())

    def robot_at(self, t: int) -> np.ndarray | None:
        """(K, 3) robot keypoints at timeline frame ``t`` (clamped to the robot's length)."""
        if self.robot is None:
            return None
        return self.robot[min(t, len(self.robot) - 1)]


def strip_frames(scene: Scene, n_frames: int) -> list[int]:
    """Timeline frames of a strip: the last observed one, then evenly spaced predicted ones.

    Raises:
        ValueError: ``n_frames < 1``.
    """
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    last_obs = scene.T_o - 1
    if scene.T_p == 0:
        times = np.linspace(0, last_obs, n_frames)
    else:
        times = np.linspace(last_obs, scene.n_frames - 1, n_frames)
    return [int(t) for t in np.round(times)]


class FrameArtists:
    """The line collections of one 3D axes, built once and updated per frame.

    One :class:`~mpl_toolkits.mplot3d.art3d.Line3DCollection` per skeleton (the human, each
    sample) and one for the robot: a handful of artists instead of one per bone, which halves
    the time a frame takes to render.
    """

    def __init__(
        self, ax: Any, scene: Scene, limits: tuple[np.ndarray, float] | None = None
    ) -> None:
        self.scene = scene
        centre, half = scene.limits() if limits is None else limits
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        for axis in "xyz":
            getattr(ax, f"set_{axis}label")(f"{axis} (m)", fontsize=7, labelpad=-2)
        ax.tick_params(labelsize=6, pad=0)
        ax.locator_params(nbins=4)  # a few ticks: readable, and fewer texts to draw per frame
        self.ax = ax

        def lines(color: str, alpha: float, lw: float) -> Line3DCollection:
            coll = Line3DCollection(np.zeros((0, 2, 3)), colors=color, alpha=alpha, linewidths=lw)
            ax.add_collection3d(coll, autolim=False)  # the limits are fixed above
            return coll

        self.human = lines(OBS_COLOR, 1.0, 2.0)  # observation, then ground truth
        n_s = 0 if scene.samples is None else len(scene.samples)
        self.samples = [
            lines(SAMPLE_COLORS[i % len(SAMPLE_COLORS)], 0.55, 1.5) for i in range(n_s)
        ]
        self.robot_lines = lines(ROBOT_COLOR, 0.9, 3.0)
        self.robot_pts = ax.plot([], [], [], "o", color=ROBOT_COLOR, ms=3)[0]
        self.title = ax.set_title("", fontsize=8)

    @staticmethod
    def _set(
        coll: Line3DCollection, pose: np.ndarray | None, bones: list[tuple[int, int]]
    ) -> None:
        if pose is None or not bones:
            coll.set_segments(np.zeros((0, 2, 3)))
        else:
            coll.set_segments(pose[np.asarray(bones)])  # (n_bones, 2, 3)

    def update(self, t: int, fps: float) -> None:
        """Draw timeline frame ``t``."""
        sc = self.scene
        observed = t < sc.T_o
        if observed:
            human, label = sc.obs[t], f"observed  t = {(t - sc.T_o + 1) / fps:+.2f} s"
        else:
            k = t - sc.T_o
            human = None if sc.gt is None else sc.gt[k]
            label = f"predicted  t = +{(k + 1) / fps:.2f} s"
        self.human.set_color(OBS_COLOR if observed else GT_COLOR)
        self._set(self.human, human, sc.bones)
        for i, coll in enumerate(self.samples):
            self._set(coll, None if observed else sc.samples[i, t - sc.T_o], sc.bones)
        rob = sc.robot_at(t)
        self._set(self.robot_lines, rob, sc.robot_links)
        if rob is None:
            self.robot_pts.set_data_3d([], [], [])
        else:
            self.robot_pts.set_data_3d(rob[:, 0], rob[:, 1], rob[:, 2])
        self.title.set_text(label)


def draw_frame(
    ax: Any, scene: Scene, t: int, fps: float, limits: tuple[np.ndarray, float] | None = None
) -> FrameArtists:
    """Draw timeline frame ``t`` of ``scene`` on a 3D axes; return its artists for later frames.

    Args:
        ax: a 3D axes (``projection="3d"``).
        scene: the checked inputs.
        t: frame on the global timeline (observation, then prediction).
        fps: frame rate of the data in Hz (for the title).
        limits: centre (3,) and half-width of the axes' cube; default the scene's own.
    """
    artists = FrameArtists(ax, scene, limits)
    artists.update(t, fps)
    return artists


def output_file(out_path: str | Path) -> Path:
    """``out_path`` as a Path, its folder made."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    return out_path


def animate(
    human_obs: Any,
    parents: Sequence[int],
    gt_future: Any | None,
    samples: Any | None,
    robot: Any | None,
    robot_links: Sequence[tuple[int, int]] | None,
    out_path: str | Path,
    fps: float = 60,
    every: int = 4,
    max_samples: int = 5,
    size: float = 4.0,
    dpi: int = 80,
    title: str | None = None,
) -> Path:
    """Write a GIF of the observation, then the ground truth and samples, with the robot.

    Args:
        human_obs: (T_o, J, 3) observed poses (numpy or torch).
        parents: J parent indices, -1 for the root.
        gt_future: (T_p, J, 3) ground-truth future, or None.
        samples: (S, T_p, J, 3) predicted samples, or None; the first ``max_samples`` are drawn.
        robot: (T, K, 3) robot keypoints over the whole window (T = T_o + T_p; a shorter stream
            holds its last frame), or None.
        robot_links: (a, b) keypoint pairs drawn as links; None draws the keypoints only.
        out_path: the ``.gif`` to write.
        fps: frame rate of the data in Hz.
        every: draw every ``every``-th frame (the GIF plays at ``fps / every``, i.e. real time).
        max_samples: at most this many samples are drawn.
        size: figure side in inches.
        dpi: resolution.
        title: optional figure title above the per-frame label.

    Returns:
        ``out_path``.

    Raises:
        ValueError: on inconsistent shapes.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    scene = Scene(human_obs, parents, gt_future, samples, robot, robot_links, max_samples)
    # No layout engine: with one, every saved frame is drawn twice (once to lay it out).
    fig = Figure(figsize=(size, size), dpi=dpi)
    fig.subplots_adjust(left=0.0, right=0.94, bottom=0.03, top=0.9 if title else 0.95)
    if title:
        fig.suptitle(title, fontsize=8)
    frames = list(range(0, scene.n_frames, every))
    if frames[-1] != scene.n_frames - 1:
        frames.append(scene.n_frames - 1)  # always end on the final predicted pose
    artists = draw_frame(fig.add_subplot(projection="3d"), scene, frames[0], fps)
    out_path = output_file(out_path)
    writer = PillowWriter(fps=max(fps / every, 1.0))
    with writer.saving(fig, str(out_path), dpi):
        for t in frames:
            artists.update(t, fps)
            writer.grab_frame()
    return out_path


def snapshot_strip(
    human_obs: Any,
    parents: Sequence[int],
    gt_future: Any | None,
    samples: Any | None,
    robot: Any | None,
    robot_links: Sequence[tuple[int, int]] | None,
    out_path: str | Path,
    n_frames: int = 4,
    fps: float = 60,
    max_samples: int = 5,
    size: float = 3.0,
    dpi: int = 100,
    title: str | None = None,
) -> Path:
    """Write a PNG of ``n_frames`` frames side by side: the last observed frame, then evenly
    spaced predicted frames up to the last one.

    Args:
        human_obs: (T_o, J, 3) observed poses.
        parents: J parent indices, -1 for the root.
        gt_future: (T_p, J, 3) ground-truth future, or None.
        samples: (S, T_p, J, 3) predicted samples, or None.
        robot: (T, K, 3) robot keypoints, or None.
        robot_links: (a, b) keypoint pairs, or None.
        out_path: the ``.png`` to write.
        n_frames: panels (>= 1).
        fps: frame rate of the data in Hz (for the panel titles).
        max_samples: at most this many samples are drawn.
        size: panel side in inches.
        dpi: resolution.
        title: optional figure title above the panels.

    Returns:
        ``out_path``.

    Raises:
        ValueError: on inconsistent shapes or ``n_frames < 1``.
    """
    scene = Scene(human_obs, parents, gt_future, samples, robot, robot_links, max_samples)
    times = strip_frames(scene, n_frames)
    fig = Figure(figsize=(size * n_frames, size), dpi=dpi, layout="constrained")
    if title:
        fig.suptitle(title, fontsize=9)
    for i, t in enumerate(times):
        draw_frame(fig.add_subplot(1, n_frames, i + 1, projection="3d"), scene, t, fps)
    out_path = output_file(out_path)
    fig.savefig(out_path)
    return out_path
