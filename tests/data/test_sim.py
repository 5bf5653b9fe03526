"""The hrc_sim simulator on its tiny variant: format, determinism, plausibility, causality."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prediflow.data import load_trials
from prediflow.data.probe import interaction_probe
from prediflow.data.sim import simulate_study
from prediflow.data.sim.skeleton import JOINT_NAMES
from prediflow.data.sim.study import assign_subjects
from prediflow.data.sim.timeline import EVENT_NAMES
from prediflow.data.sim.validate import point_segment_distance, validate_trials
from prediflow.data.trial import load_trial_dir, save_trial_dir

TINY = {"n_trials": 6, "split": (4, 1, 1), "trial_seconds": 40.0}


@pytest.fixture(scope="module")
def tiny():
    return simulate_study(**TINY, seed=0)


def test_format(tiny):
    assert [t.split for t in tiny] == ["train"] * 4 + ["val", "test"]
    for t in tiny:
        assert t.human.shape == (t.n_frames, 24, 3) and t.human.dtype == np.float32
        assert t.robot.shape == (t.n_frames, 8, 3) and t.robot_q.shape == (t.n_frames, 6)
        assert 38 * 60 <= t.n_frames <= 42 * 60 and t.fps == 60.0
        assert t.skeleton.joint_names == JOINT_NAMES
        assert t.event_names == EVENT_NAMES and t.keypoint_names[-1] == "tool_tip"
        json.dumps(t.meta)  # the manifest stores meta as JSON
    # Test and validation people also appear in training.
    train_people = {t.subject for t in tiny if t.split == "train"}
    assert {t.subject for t in tiny if t.split != "train"} <= train_people


def test_deterministic_and_seeded():
    a = simulate_study(n_trials=2, split=(1, 1, 0), trial_seconds=8.0, seed=3)
    b = simulate_study(n_trials=2, split=(1, 1, 0), trial_seconds=8.0, seed=3)
    c = simulate_study(n_trials=2, split=(1, 1, 0), trial_seconds=8.0, seed=4)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.human, y.human)
        np.testing.assert_array_equal(x.robot_q, y.robot_q)
        np.testing.assert_array_equal(x.events, y.events)
    assert not np.array_equal(a[0].human[:100], c[0].human[:100])


def test_bad_split_raises():
    with pytest.raises(ValueError, match="split"):
        simulate_study(n_trials=5, split=(4, 1, 1))


def test_subject_assignment_paper_split():
    rows = assign_subjects((24, 4, 4), 8)
    people = {s: {p for name, p in rows if name == s} for s in ("train", "val", "test")}
    assert len(people["train"]) == 6
    assert people["test"] - people["train"] and people["test"] & people["train"]
    assert people["val"] - people["train"] and people["val"] & people["train"]
    assert not (people["test"] - people["train"]) & people["val"]


def test_bones_exactly_constant_without_noise():
    t = simulate_study(n_trials=1, split=(1, 0, 0), trial_seconds=10.0, noise_std=0.0)[0]
    par = np.array(t.skeleton.parents)
    child = np.nonzero(par >= 0)[0]
    bones = np.linalg.norm(t.human[:, child] - t.human[:, par[child]], axis=-1)
    assert bones.std(0).max() < 1e-4


def test_validation_numbers(tiny):
    v = validate_trials(tiny)
    assert v["bone_std_max"] < 0.005  # with the 3 mm tracking noise
    assert v["wrist_speed_p50"] > 0.02 and v["wrist_speed_p99"] < 3.0
    assert v["wrist_acc_p99"] < 30.0
    assert v["penetration_share"] < 0.002  # no contact outside handovers
    assert v["n_handovers"] >= 6 and v["handover_dist_max"] < 0.05
    assert v["robot_speed_ratio_max"] < 0.5  # within the UR5e's 180 deg/s


def test_every_event_occurs(tiny):
    counts = np.bincount(np.concatenate([t.events for t in tiny]), minlength=len(EVENT_NAMES))
    assert (counts > 0).all(), dict(zip(EVENT_NAMES, counts.tolist(), strict=True))


def test_robot_leads_human_in_robot_initiated_handovers(tiny):
    """The robot is already moving when the person starts to reach (0.3-0.8 s later)."""
    n = 0
    for t in tiny:
        tip_speed = np.linalg.norm(np.gradient(t.robot[:, -1], axis=0), axis=-1) * t.fps
        for s in t.meta["segments"]:
            if s["label"] == "handover_r2h" and s["initiator"] == "robot":
                n += 1
                lead = slice(max(s["start"] - 15, 0), s["start"])
                assert tip_speed[lead].min() > 0.005  # moving during the 0.25 s before
                assert tip_speed[s["start"] - 1] > 0.05
    assert n >= 4


def test_handover_brings_hand_to_gripper(tiny):
    hands = [JOINT_NAMES.index("l_hand"), JOINT_NAMES.index("r_hand")]
    for t in tiny:
        for s in t.meta["segments"]:
            if s["label"].startswith("handover") and s["end"] > s["start"]:
                sl = slice(s["start"], s["end"])
                d = np.linalg.norm(t.human[sl][:, hands] - t.robot[sl, -1][:, None], axis=-1)
                assert d.min() < 0.05


def test_point_segment_distance():
    p = np.array([[[0.0, 1.0, 0.0], [2.0, 0.0, 0.0]]])  # (1, 2, 3)
    a, b = np.zeros((1, 1, 3)), np.array([[[1.0, 0.0, 0.0]]])
    np.testing.assert_allclose(point_segment_distance(p, a, b)[0, :, 0], [1.0, 1.0])


def test_save_load_round_trip(tiny, tmp_path):
    save_trial_dir(tiny[:2], tmp_path)
    back = load_trial_dir(tmp_path)
    np.testing.assert_array_equal(back[1].robot, tiny[1].robot)
    assert back[0].meta["segments"] == tiny[0].meta["segments"]


def test_robot_past_helps_predict_human_future():
    """The probe on data=hrc_sim_tiny, sized to fit a ridge on (10 trials of 60 s, split
    8/1/1, 3 people: 1.1-1.5 s to generate, ~230 held-out windows). Measured with ridge 1 on
    seeds 0..9: overall held-out gain 2.7-6.2 % (seed 0: 3.7 %), robot-to-human handover
    windows 10.4-17.3 % (seed 0: 10.4 %). With the earlier 6-trial tiny the overall gain was
    -1.0 to 4.8 %: with 4 training trials the robot features mostly add variance. The full
    study's margins are reported in docs/hrc_sim.md."""
    study = load_trials("hrc_sim_tiny", cache_dir=None)  # the data=hrc_sim_tiny variant
    assert len(study) == 10 and sum(t.split == "train" for t in study) == 8
    r = interaction_probe(study, ridge=1.0)["heldout"]
    assert r["gain"] > 0.02  # the robot's past improves the prediction of the human's future
    assert r["ade_robot"] < r["ade_human"]
    assert r["per_event"]["handover_r2h"]["gain"] > 0.08


def test_render_strip(tiny, tmp_path):
    from prediflow.data.sim.render import render_strip

    out = render_strip(tiny[0], [0, 60], tmp_path / "strip.png", title="tiny")
    assert out.stat().st_size > 10_000


def test_event_frames_span_the_first_segment(tiny):
    from prediflow.viz.sim_strip import event_frames

    trial = next(t for t in tiny if "handover_r2h" in {t.event_names[e] for e in t.events})
    code = trial.event_names.index("handover_r2h")
    frames = event_frames(trial, "handover_r2h", n=4, lead_s=0.5)
    first = int(np.flatnonzero(trial.events == code)[0])
    assert len(frames) == 4 and frames == sorted(frames)
    assert frames[0] == max(first - 30, 0)
    assert trial.events[frames[-1]] == code and trial.events[frames[-1] + 1] != code
    with pytest.raises(ValueError, match="unknown event"):
        event_frames(trial, "juggling")
