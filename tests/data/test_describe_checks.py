"""Data checks of ``python -m prediflow.data.describe`` (#16 item 5): velocity outliers, tracking
glitches and units on tiny synthetic arrays, the handover config, and the real handover data
when the research-only folder is present (skipped otherwise)."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from prediflow.data.checks import (
    MAX_SPEED,
    SPIKE_M,
    body_extent,
    bone_lengths,
    check_stream,
    check_trials,
    frozen_frames,
    invalid_joints,
    joint_speeds,
    recorded_rate,
    spikes,
    unit_verdict,
    velocity_outliers,
)
from prediflow.data.describe import check_lines, render, trajectory_line
from prediflow.data.trial import Skeleton, Trial
from tests.conftest import compose_cfg

SHARED_HANDOVER = Path(__file__).parents[2].parent / "shared" / "data" / "dynamic_handover_h2h"
HANDOVER = Path(os.environ.get("PREDIFLOW_HANDOVER", SHARED_HANDOVER))


def stream(T: int, J: int = 2) -> np.ndarray:
    """(T, J, 3) joints standing still, joint j at x = j metres, z = 1."""
    x = np.zeros((T, J, 3))
    x[:, :, 0] = np.arange(J)
    x[:, :, 2] = 1.0
    return x


# ---------------------------------------------------------------------------- velocity


def test_joint_speeds_by_hand() -> None:
    x = stream(3)
    x[1:, 0, 0] += [0.1, 0.2]  # joint 0: 0.1 m per frame in x -> 1 m/s at 10 Hz
    x[2, 1, :2] += [0.3, 0.4]  # joint 1: one 0.5 m step -> 5 m/s
    v = joint_speeds(x, fps=10.0)
    np.testing.assert_allclose(v, [[1.0, 0.0], [1.0, 5.0]])


def test_velocity_outliers_threshold_is_strict_and_names_the_peak() -> None:
    x = stream(4)
    x[2:, 1, 1] += 0.5  # joint 1 jumps 0.5 m in one step of 0.1 s: 5 m/s
    out = velocity_outliers(x, fps=10.0, max_speed=5.0)
    assert out == {"steps": 3, "outliers": 0, "peak_speed": pytest.approx(5.0), "peak_joint": 1}
    assert velocity_outliers(x, fps=10.0, max_speed=4.9)["outliers"] == 1
    x[3, 0, 0] = np.nan  # NaN is not an outlier (it is counted by invalid_joints)
    out = velocity_outliers(x, fps=10.0, max_speed=4.9)
    assert out["outliers"] == 1 and out["peak_speed"] == pytest.approx(5.0)
    assert MAX_SPEED == 10.0  # the threshold docs/data.md states


# ---------------------------------------------------------------------------- glitches


def test_frozen_frames_counts_repeats_and_the_longest_run() -> None:
    # Poses A A A B B C: frames 1, 2 and 4 repeat their predecessor; A is held 3 frames.
    x = stream(6)
    x[3:5, 0, 0] += 0.05
    x[5, 0, 0] += 0.10
    assert frozen_frames(x) == {"repeated": 3, "longest_run": 3}
    moving = stream(4)
    moving[:, 1, 2] += np.arange(4) * 1e-3  # 1 mm per frame is motion, not a repeat
    assert frozen_frames(moving) == {"repeated": 0, "longest_run": 1}
    assert frozen_frames(moving, tol=2e-3)["repeated"] == 3
    assert frozen_frames(np.zeros((0, 2, 3))) == {"repeated": 0, "longest_run": 0}


def test_invalid_joints_tells_lost_joints_from_fixed_points() -> None:
    x = stream(4, J=3)
    x[:, 0] = 0.0  # joint 0 at the origin in every frame: a fixed point (a robot base)
    x[1, 1] = 0.0  # joint 1 lost in frame 1 (tracker writes the origin)
    x[2, 2, 1] = np.inf
    x[3, 2, 0] = np.nan
    assert invalid_joints(x) == {"nonfinite": 2, "zero": 1, "fixed_at_origin": 1}
    assert invalid_joints(stream(3)) == {"nonfinite": 0, "zero": 0, "fixed_at_origin": 0}


def test_spikes_are_one_frame_jumps_out_of_line() -> None:
    x = stream(7)
    x[:, 0, 0] += np.arange(7) * 0.2  # steady motion: on the line through its neighbours
    assert spikes(x) == 0
    x[3, 1, 1] += 0.15  # frame 3 off by 0.15 m; frames 2 and 4 off their midpoints by 0.075
    assert spikes(x) == 1
    x[3, 1, 1] += 0.10  # 0.25 m: now frames 2 and 4 are 0.125 m off as well
    assert spikes(x) == 3
    y = stream(3)
    y[1, 0, 0] += SPIKE_M  # exactly at the threshold: strict, no spike
    assert spikes(y) == 0 and spikes(y, spike_m=0.09) == 1
    assert spikes(stream(2)) == 0


# ---------------------------------------------------------------------------- units


def test_body_extent_and_unit_verdict() -> None:
    x = stream(5)
    x[:, 1] = [0.0, 0.0, 1.7]
    x[:, 0] = [0.0, 0.0, 0.0]  # 1.7 m from the feet to the head
    assert body_extent(x) == pytest.approx(1.7)
    assert unit_verdict(body_extent(x)) == "metres"
    assert unit_verdict(body_extent(100 * x)) == "centimetres?"
    assert unit_verdict(body_extent(1000 * x)) == "millimetres?"
    assert unit_verdict(0.05) == "unknown" and unit_verdict(float("nan")) == "unknown"
    assert unit_verdict(0.3) == "metres" and unit_verdict(3.0) == "metres"  # inclusive range
    x[2] = np.nan  # frames with a NaN joint are left out
    assert body_extent(x) == pytest.approx(1.7)
    assert np.isnan(body_extent(np.zeros((0, 2, 3))))


def test_bone_lengths_follow_the_parents() -> None:
    x = np.zeros((2, 3, 3))
    x[:, 1] = [0.0, 0.0, 0.5]
    x[:, 2] = [0.3, 0.0, 0.9]  # child of joint 1: (0.3, 0, 0.4) away -> 0.5 m
    x[1, 2] = [0.0, 0.0, 1.1]  # 0.6 m in frame 1
    np.testing.assert_allclose(bone_lengths(x, (-1, 0, 1)), [[0.5, 0.5], [0.5, 0.6]])
    with pytest.raises(ValueError, match="parents"):
        bone_lengths(x, (-1, 0))
    out = check_stream(x, fps=10.0, parents=(-1, 0, 1))
    np.testing.assert_allclose(out["bone_std_m"], [0.0, 0.05])


# ---------------------------------------------------------------------------- rates, trials


def test_upsampled_trials_are_checked_at_their_recorded_rate() -> None:
    x = np.arange(5 * 2 * 3, dtype=float).reshape(5, 2, 3)  # 2T - 1 frames of a 3-frame trial
    meta = {"upsampled": True, "source_fps": 30.0}
    y, fps = recorded_rate(x, 60.0, meta)
    assert fps == 30.0 and np.array_equal(y, x[::2])
    assert recorded_rate(x, 60.0, {"upsampled": False})[1] == 60.0
    assert recorded_rate(x[:4], 60.0, meta)[1] == 60.0  # length does not fit the ratio
    assert recorded_rate(x, 45.0, meta)[1] == 45.0  # not an integer ratio


def _trial(tid: str, human: np.ndarray, robot: np.ndarray | None = None, **meta) -> Trial:  # noqa: ANN003
    skel = Skeleton("two", ("root", "head"), (-1, 0))
    names = None if robot is None else ("base", "tool")
    return Trial(
        human=human, fps=10.0, skeleton=skel, trial_id=tid, robot=robot, keypoint_names=names,
        robot_name=None if robot is None else "ur5e", meta=meta,
    )  # fmt: skip


def tall_person(T: int) -> np.ndarray:
    x = np.zeros((T, 2, 3))
    x[:, 1, 2] = 1.7
    return x


def test_check_trials_sums_up_and_names_the_worst() -> None:
    a = tall_person(6)
    a[3, 1, 0] += 2.0  # a 2 m one-frame jump of the head: 2 steps at 20 m/s and 3 spikes
    b = tall_person(4)
    b[2:] = b[1]  # already constant; nothing flagged
    robot = np.zeros((6, 2, 3))
    robot[:, 1] = [0.5, 0.0, 0.8]  # a base fixed at the origin and a resting tool
    out = check_trials([_trial("a", a, robot), _trial("b", b)], "human")
    assert (out["trials"], out["frames"], out["steps"]) == (2, 10, 8)
    assert out["outliers"] == 2 and out["spikes"] == 3
    assert out["peak_speed"] == pytest.approx(20.0)
    assert (out["peak_joint"], out["peak_trial"]) == ("head", "a")
    assert out["repeated"] == 5 + 3 - 2  # a: 5 steps, 2 of them moving; b: 3 steps
    assert out["units"] == "metres" and out["off_scale_trials"] == []
    assert out["extent_m"]["median"] == pytest.approx(1.7)
    assert out["worst_trials"] == {"a": {"outliers": 2, "spikes": 3}}
    assert out["bone_std_m"]["worst_bone"] == "head"
    assert out["checked_fps"] == [10.0]
    rob = check_trials([_trial("a", a, robot), _trial("b", b)], "robot")
    assert rob["trials"] == 1 and rob["fixed_at_origin"] == 1 and rob["zero"] == 0
    assert "bone_std_m" not in rob and rob["robot_names"] == ["ur5e"]
    lines = check_lines({"robot": rob})
    assert lines[0] == (
        "data checks, robot / partner slot (ur5e) (1 trials, 5 frame steps at 10 Hz):"
    )
    assert lines[2].endswith("1 keypoint(s) fixed at the origin (a robot at rest repeats frames)")
    assert lines[3].startswith("  units: extent 0.943 m")  # base to tool: |(0.5, 0, 0.8)|
    assert check_trials([_trial("b", b)], "robot") is None
    mm = check_trials([_trial("mm", 1000 * a)], "human")
    assert mm["units"] == "millimetres?" and mm["off_scale_trials"] == ["mm"]


def test_render_prints_thresholds_and_counts() -> None:
    a = tall_person(6)
    a[3, 1, 0] += 2.0
    checks = {"human": check_trials([_trial("a", a)], "human"), "robot": None}
    lines = check_lines(checks)
    assert lines[0] == "data checks, human (1 trials, 5 frame steps at 10 Hz):"
    assert "2 steps (40.00 %) with a joint faster than 10 m/s; peak 20 m/s (head, a)" in lines[1]
    assert "3 spike frames (a joint > 0.1 m off its neighbours' midpoint)" in lines[2]
    assert "body extent 1.7 m - 1.7 m (median 1.7 m): metres" in lines[3]
    assert lines[4] == "  most flagged: a (2 fast, 3 spikes)"
    splits = {"train": {"trial_seconds": {"min": 2.0, "median": 3.25, "max": 9.0}}, "val": {}}
    assert (
        trajectory_line(splits) == "trial lengths (s, min / median / max): train 2.0 / 3.2 / 9.0"
    )
    stats = {
        "name": "x", "fps": 10.0, "t_obs": 5, "t_pred": 20, "n_joints": 2, "has_robot": False,
        "splits": {"train": {"trials": 1, "subjects": [""], "frames": 6, "hours": 0.0,
                             "windows": 0, "trial_seconds": splits["train"]["trial_seconds"]}},
        "checks": checks,
    }  # fmt: skip
    out = io.StringIO()
    render(stats, Console(file=out, width=200))
    text = out.getvalue()
    assert "trial lengths (s, min / median / max): train 2.0" in text
    assert "with a joint faster than 10 m/s" in text and "robot / partner" not in text


# ---------------------------------------------------------------------------- configs


def test_handover_config_no_mirror_no_plus_and_hrc_sim_unchanged() -> None:
    cfg = compose_cfg("train", ["data=handover", "data.source.include_variation=true"])
    assert cfg.data.source.include_variation is True  # no "+" needed
    assert dict(cfg.data.augment) == {"p_rotate": 0.5, "p_mirror_x": 0.0, "p_mirror_y": 0.0}
    sim = compose_cfg("train", ["data=hrc_sim"])
    assert dict(sim.data.augment) == {"p_rotate": 0.5, "p_mirror_x": 0.5, "p_mirror_y": 0.5}
    cpu = compose_cfg("train", ["data=handover", "experiment=cpu"])
    assert set(dict(cpu.data.augment).values()) == {0.0}


# ---------------------------------------------------------------------------- real data


@pytest.fixture(scope="module")
def handover_trials() -> tuple[list[Trial], list[Trial]]:
    from prediflow.data.readers.handover import read_handover

    if not HANDOVER.is_dir():
        pytest.skip(f"research-only handover data not available at {HANDOVER}")
    kw = {"max_files": 6, "include_variation": True}
    return read_handover(HANDOVER, fps=60.0, **kw), read_handover(HANDOVER, fps=30.0, **kw)


def test_real_handover_data_is_in_metres_and_checked_at_30_hz(handover_trials) -> None:  # noqa: ANN001
    at60, at30 = handover_trials
    for t60, t30 in zip(at60, at30, strict=True):
        y, fps = recorded_rate(t60.human, t60.fps, t60.meta)
        assert fps == 30.0 and np.array_equal(y, t30.human)  # the original frames, exactly
    human = check_trials(at60, "human")
    assert human["checked_fps"] == [30.0] and human["trials"] == 12
    assert human["units"] == "metres" and human["off_scale_trials"] == []
    assert 1.3 < human["extent_m"]["median"] < 1.8  # a standing adult, head to foot
    assert human["nonfinite"] == 0 and human["zero"] == 0
    assert human["bone_std_m"]["median"] < 0.02  # ZED noise: mm to cm (dataset README)
    assert human["outliers"] <= 0.02 * human["steps"]
    partner = check_trials(at60, "robot")
    assert partner["units"] == "metres" and partner["trials"] == 12
    assert check_trials(at60, "human") == check_trials(at30, "human")
