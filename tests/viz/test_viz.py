"""GIF and PNG rendering on a tiny 4-joint skeleton and a 3-keypoint robot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from prediflow.report.plots import plot_horizon
from prediflow.report.runs import RunGroup, Stat
from prediflow.viz import animate, snapshot_strip

PARENTS = [-1, 0, 1, 1]  # pelvis -> neck -> two arms
LINKS = [(0, 1), (1, 2)]
T_O, T_P, S = 3, 4, 7


@pytest.fixture
def scene() -> dict:
    rng = np.random.default_rng(0)
    base = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.2, 0, 1.3], [-0.2, 0, 1.3]])
    t = np.arange(T_O + T_P, dtype=float)[:, None, None] / 60
    human = base + np.array([0.5, 0.0, 0.0]) * t  # (T, 4, 3), walking along x
    robot = np.broadcast_to(
        np.array([[0.8, 0, 0], [0.8, 0, 0.5], [0.5, 0, 0.7]]), (T_O + T_P, 3, 3)
    ).copy()
    return {
        "human_obs": human[:T_O],
        "parents": PARENTS,
        "gt_future": human[T_O:],
        "samples": human[T_O:][None] + rng.normal(0, 0.02, (S, T_P, 4, 3)),
        "robot": robot,
        "robot_links": LINKS,
    }


def test_animate_gif(scene: dict, tmp_path: Path) -> None:
    out = animate(**scene, out_path=tmp_path / "a.gif", every=2, max_samples=2, size=2, dpi=40)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 4  # frames 0, 2, 4, 6 of T = 7 (6 is the last)


def test_animate_without_optional_streams(scene: dict, tmp_path: Path) -> None:
    out = animate(
        scene["human_obs"],
        PARENTS,
        None,
        None,
        None,
        None,
        tmp_path / "o.gif",
        every=1,
        size=2,
        dpi=40,
    )
    with Image.open(out) as im:
        assert im.n_frames == T_O


def test_snapshot_strip_png(scene: dict, tmp_path: Path) -> None:
    out = snapshot_strip(**scene, out_path=tmp_path / "s.png", n_frames=3, size=2, dpi=40)
    with Image.open(out) as im:
        assert im.format == "PNG"
        assert im.size[0] > 2 * im.size[1]  # three panels side by side


def test_bad_shapes_raise(scene: dict, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"samples must have shape \(S, T_p, J, 3\)"):
        animate(**{**scene, "samples": scene["gt_future"]}, out_path=tmp_path / "x.gif")
    with pytest.raises(ValueError, match="parents has 3 entries"):
        animate(**{**scene, "parents": [-1, 0, 1]}, out_path=tmp_path / "x.gif")
    with pytest.raises(ValueError, match="robot link"):
        snapshot_strip(**{**scene, "robot_links": [(0, 5)]}, out_path=tmp_path / "x.png")


def test_plot_horizon(tmp_path: Path) -> None:
    stats = {
        "test/fde_0.5s_median": Stat(0.1),
        "test/fde_1s_median": Stat(0.2, 0.01, 2),
        "test/fde_1s_best": Stat(0.1),
        "test/ade_median": Stat(0.3),
    }
    group = RunGroup("SwiftDiff + PrediFlow", {}, [], stats)
    out = plot_horizon([group], tmp_path / "h.png")
    with Image.open(out) as im:
        assert im.format == "PNG"
    assert (
        plot_horizon(
            [RunGroup("x", {}, [], {"test/ade_median": Stat(0.3)})], tmp_path / "none.png"
        )
        is None
    )
    assert not (tmp_path / "none.png").exists()
