"""A strip of 3D snapshots of one trial (human skeleton, robot links, workstation)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from prediflow.data.trial import Trial  # noqa: E402


def _box(ax, lo, hi, **kw) -> None:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    for xs, ys, zs in (
        ([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], [z0] * 5),
        ([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], [z1] * 5),
    ):
        ax.plot(xs, ys, zs, **kw)
    for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
        ax.plot([x, x], [y, y], [z0, z1], **kw)


def render_strip(
    trial: Trial,
    frames: list[int],
    path: str | Path,
    links: tuple[tuple[int, int], ...] | None = None,
    title: str | None = None,
) -> Path:
    """Draw one 3D panel per frame and save a PNG.

    Args:
        trial: the trial to draw (robot keypoints optional).
        frames: frame indices, one panel each.
        path: output PNG.
        links: robot segments as keypoint index pairs (default: consecutive keypoints).
        title: figure title.

    Returns:
        The PNG path.
    """
    path = Path(path)
    par = trial.skeleton.parents
    names = trial.skeleton.joint_names
    fig = plt.figure(figsize=(4.2 * len(frames), 5.0))
    for k, f in enumerate(frames):
        ax = fig.add_subplot(1, len(frames), k + 1, projection="3d")
        h = trial.human[f]
        for j, p in enumerate(par):
            if p >= 0:
                side = names[j][:2]
                color = "tab:blue" if side == "l_" else "tab:red" if side == "r_" else "k"
                ax.plot(*np.stack([h[p], h[j]]).T, color=color, lw=2)
        if trial.robot is not None:
            r = trial.robot[f]
            pairs = links or tuple((i, i + 1) for i in range(len(r) - 1))
            for i, j in pairs:
                ax.plot(
                    *np.stack([r[i], r[j]]).T, color="tab:orange", lw=5, solid_capstyle="round"
                )
            ax.scatter(*r[-1], color="tab:green", s=25)
        _box(ax, (0.32, -0.23, 0.0), (0.72, 0.23, 0.2), color="0.6", lw=0.8)  # PC case
        _box(ax, (-0.6, -0.8, 0.0), (0.8, 0.8, 0.0), color="0.8", lw=0.8)  # table top
        label = ""
        if trial.events is not None and trial.event_names is not None:
            label = trial.event_names[int(trial.events[f])]
        ax.set_title(f"t = {f / trial.fps:.2f} s\n{label}", fontsize=10)
        ax.set_xlim(-0.45, 1.15)
        ax.set_ylim(-0.6, 0.7)
        ax.set_zlim(-0.85, 0.85)
        ax.set_box_aspect((1.6, 1.3, 1.7))
        ax.view_init(elev=16, azim=-58)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
