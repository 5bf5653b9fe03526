"""Tests for prediflow.data.readers (npz, handover, BVH and KTH readers).

Readers are exercised on synthetic files written here, and on the shared datasets when
``<workspace>/shared/data/...`` exists (skipped otherwise: the handover data is research-only
and never shipped).
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from prediflow.data.readers.bvh import read_bvh
from prediflow.data.readers.bvh_format import bvh_positions, parse_bvh
from prediflow.data.readers.handover import (
    BODY34,
    GIVER_UPPER_BODY,
    RestrictedUnpickler,
    load_pickle_restricted,
    read_handover,
)
from prediflow.data.readers.kth import read_kth
from prediflow.data.readers.npz import read_npz
from prediflow.data.trial import Skeleton, Trial, save_trial_dir

SHARED = Path(__file__).parents[2].parent / "shared" / "data"
CMU = SHARED / "cmu_mocap_131_bvh"
HANDOVER = SHARED / "dynamic_handover_h2h"
KTH = SHARED / "kth_h2h_handover_sample"


def _need(path: Path) -> None:
    if not path.is_dir():
        pytest.skip(f"shared dataset not available at {path}")


# ---------------------------------------------------------------------------------------------
# npz
# ---------------------------------------------------------------------------------------------

SKEL = Skeleton("toy", ("root", "a", "b"), (-1, 0, 1))


def _trials() -> list[Trial]:
    rng = np.random.default_rng(0)
    return [
        Trial(
            human=rng.normal(size=(T, 3, 3)),
            fps=60.0,
            skeleton=SKEL,
            trial_id=f"t{i}",
            subject=f"s{i}",
            split=split,
            robot=rng.normal(size=(T, 2, 3)),
            robot_q=rng.normal(size=(T, 6)),
            robot_name="ur5e",
            keypoint_names=("base", "tool"),
            events=np.arange(T) % 2,
            event_names=("idle", "reach"),
        )
        for i, (T, split) in enumerate([(10, "train"), (7, "test")])
    ]


def test_npz_round_trip(tmp_path: Path) -> None:
    src = _trials()
    save_trial_dir(src, tmp_path)
    back = read_npz(tmp_path)
    assert [t.trial_id for t in back] == ["t0", "t1"]
    for a, b in zip(src, back, strict=True):
        for key in ("human", "robot", "robot_q", "events"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert (a.split, a.subject, a.skeleton, a.fps) == (b.split, b.subject, b.skeleton, b.fps)
        assert b.keypoint_names == a.keypoint_names and b.event_names == a.event_names
    over = read_npz(tmp_path, splits={"t1": "val"})
    assert [t.split for t in over] == ["train", "val"]


def test_npz_errors(tmp_path: Path) -> None:
    save_trial_dir(_trials(), tmp_path)
    with pytest.raises(ValueError, match="unknown trial ids"):
        read_npz(tmp_path, splits={"nope": "val"})
    with pytest.raises(ValueError, match="splits must be one of"):
        read_npz(tmp_path, splits={"t0": "holdout"})
    with pytest.raises(FileNotFoundError, match="manifest"):
        read_npz(tmp_path / "missing")
    (tmp_path / "t1.npz").unlink()
    with pytest.raises(FileNotFoundError, match="t1.npz"):
        read_npz(tmp_path)
    human = np.zeros((5, 3, 3), dtype=np.float32)
    human[2, 1, 0] = np.nan
    np.savez(tmp_path / "t1.npz", human=human)
    with pytest.raises(ValueError, match="NaN"):
        read_npz(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_npz(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"fps": 60.0}))
    with pytest.raises(ValueError, match="missing key"):
        read_npz(tmp_path)


# ---------------------------------------------------------------------------------------------
# handover (synthetic pickles, then the real data)
# ---------------------------------------------------------------------------------------------


def _write_handover(folder: Path, n: int, T: int = 20, prefix: str = "motion_normal") -> None:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    for i in range(n):
        d = {
            "pose_receiver": rng.normal(size=(T, 34, 3)),
            "pose_giver": rng.normal(size=(T, 34, 3)),
            "pose_object": rng.normal(size=(T, 3)),
            "quat_object": rng.normal(size=(T, 4)),
        }
        # protocol 4 references exactly the globals the real files use
        (folder / f"{prefix}_{i}.pkl").write_bytes(pickle.dumps(d, protocol=4))


def test_body34_tree() -> None:
    assert BODY34.n_joints == 34 and len(GIVER_UPPER_BODY) == 24
    bones = {
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 26),
        (26, 27),
        (27, 28),
        (27, 29),
        (27, 30),
        (27, 31),
        (2, 4),
        (4, 5),
        (5, 6),
        (6, 7),
        (7, 8),
        (8, 9),
        (7, 10),
        (2, 11),
        (11, 12),
        (12, 13),
        (13, 14),
        (14, 15),
        (15, 16),
        (14, 17),
        (0, 18),
        (18, 19),
        (19, 20),
        (20, 21),
        (20, 32),
        (0, 22),
        (22, 23),
        (23, 24),
        (24, 25),
        (24, 33),
    }
    assert {(p, j) for j, p in enumerate(BODY34.parents) if p >= 0} == bones


def test_handover_synthetic(tmp_path: Path) -> None:
    _write_handover(tmp_path / "whole_motions", 10)
    _write_handover(tmp_path / "whole_motions", 3, prefix="motion_variation")
    trials = read_handover(tmp_path, fps=60.0)
    assert [t.trial_id for t in trials] == [f"motion_normal_{i}" for i in range(10)]
    assert sorted(t.split for t in trials).count("train") == 7
    assert sorted(t.split for t in trials).count("val") == 2  # boundaries round half up: 7, 9
    raw = pickle.loads((tmp_path / "whole_motions" / "motion_normal_3.pkl").read_bytes())
    t = trials[3]
    assert t.human.shape == (39, 34, 3) and t.robot.shape == (39, 24, 3)
    np.testing.assert_array_equal(t.human[::2], raw["pose_receiver"].astype(np.float32))
    np.testing.assert_array_equal(
        t.robot[::2], raw["pose_giver"][:, GIVER_UPPER_BODY].astype(np.float32)
    )
    assert t.meta["upsampled"] and t.robot_name == "partner_giver" and t.subject == "unknown"
    assert t.keypoint_names[18:] == (
        "HEAD",
        "NOSE",
        "LEFT_EYE",
        "LEFT_EAR",
        "RIGHT_EYE",
        "RIGHT_EAR",
    )
    # deterministic; the seed changes the split; variation files are split on their own
    assert [x.split for x in read_handover(tmp_path)] == [x.split for x in trials]
    splits = {s: [x.split for x in read_handover(tmp_path, seed=s)] for s in range(5)}
    assert len({tuple(v) for v in splits.values()}) > 1
    both = read_handover(tmp_path, include_variation=True, max_files=2)
    assert [x.meta["kind"] for x in both] == ["normal"] * 2 + ["variation"] * 2
    native = read_handover(tmp_path, fps=30.0, max_files=1)[0]
    assert native.n_frames == 20 and not native.meta["upsampled"]


def test_handover_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="research-only"):
        read_handover(tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match="motion_normal"):
        read_handover(tmp_path)
    with pytest.raises(ValueError, match="split_fractions"):
        read_handover(tmp_path, split_fractions=(0.5, 0.5, 0.5))
    bad = tmp_path / "bad"
    _write_handover(bad, 1)
    path = bad / "motion_normal_0.pkl"
    rng = np.random.default_rng(0)
    cases = [
        ({"pose_giver": rng.normal(size=(5, 34, 3))}, "missing key 'pose_receiver'"),
        (
            {
                "pose_receiver": rng.normal(size=(5, 33, 3)),
                "pose_giver": rng.normal(size=(5, 34, 3)),
            },
            r"must be \(T >= 2, 34, 3\)",
        ),
        (
            {
                "pose_receiver": np.full((5, 34, 3), np.nan),
                "pose_giver": rng.normal(size=(5, 34, 3)),
            },
            "NaN",
        ),
        (
            {
                "pose_receiver": rng.normal(size=(5, 34, 3)),
                "pose_giver": rng.normal(size=(6, 34, 3)),
            },
            "differ in length",
        ),
        ([1, 2], "expected a dict"),
    ]
    for obj, msg in cases:
        path.write_bytes(pickle.dumps(obj, protocol=4))
        with pytest.raises(ValueError, match=msg) as err:
            read_handover(bad)
        assert "motion_normal_0.pkl" in str(err.value)


def test_restricted_unpickler_refuses_code(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    # protocol-0 pickle calling os.system("touch <marker>")
    evil = f"cos\nsystem\n(S'touch {marker}'\ntR.".encode()
    path = tmp_path / "motion_normal_0.pkl"
    path.write_bytes(evil)
    with pytest.raises(pickle.UnpicklingError, match=r"refused to load global os\.system"):
        load_pickle_restricted(path)
    with pytest.raises(ValueError, match="refused"):
        read_handover(tmp_path)
    assert not marker.exists()
    arr = np.arange(6.0).reshape(2, 3)
    import io

    out = RestrictedUnpickler(io.BytesIO(pickle.dumps({"a": arr}, protocol=4))).load()
    np.testing.assert_array_equal(out["a"], arr)


def test_handover_real() -> None:
    _need(HANDOVER)
    trials = read_handover(str(HANDOVER), fps=60.0, max_files=4)
    assert len(trials) == 4
    for t in trials:
        assert t.fps == 60.0 and t.robot.shape[1:] == (24, 3) and t.human.shape[1:] == (34, 3)
        assert np.isfinite(t.human).all() and np.isfinite(t.robot).all()
        assert t.meta["upsampled"]
        assert 0.6 < np.median(t.human[:, 0, 2]) < 1.2  # pelvis height: z is up, metres
    assert {t.split for t in trials} <= {"train", "val", "test"}


# ---------------------------------------------------------------------------------------------
# BVH (a hand-computable file, then CMU subject 131)
# ---------------------------------------------------------------------------------------------

TINY_BVH = """HIERARCHY
ROOT root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT a
  {
    OFFSET 1 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT b
    {
      OFFSET 0 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 2 0
      }
    }
  }
}
MOTION
Frames: 5
Frame Time: 0.5
0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 0 0 0 0
0 0 0 90 90 0 0 0 0 0 0 0
0 0 0 0 0 0 90 0 0 0 0 0
0 0 0 0 0 0 0 0 0 90 90 0
"""
# (F, [root, a, b, b_end], 3), native Y-up units, worked out by hand:
# f1 root at (1,2,3) turned Rz(90): a = root + Rz(90)(1,0,0); b_end = b + Rz(90)(0,2,0)
# f2 root R = Rz(90) Ry(90) (intrinsic, channel order): a = R(1,0,0) = (0,0,-1)
# f3 a's Xrotation 90: b_end = a + Rx(90)(0,2,0) = (1,0,2)
# f4 b's R = Rz(90) Rx(90): b_end = b + (0,0,2)  (Rx(90) Rz(90) would give (-1,0,0))
TINY_EXPECTED = np.array([
    [[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 2, 0]],
    [[1, 2, 3], [1, 3, 3], [1, 3, 3], [-1, 3, 3]],
    [[0, 0, 0], [0, 0, -1], [0, 0, -1], [-2, 0, -1]],
    [[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 2]],
    [[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 2]],
], dtype=np.float64)  # fmt: skip


def test_bvh_parse_and_fk() -> None:
    bvh = parse_bvh(TINY_BVH)
    assert bvh.names == ("root", "a", "b", "b_end")
    assert bvh.parents == (-1, 0, 1, 2)
    assert bvh.end_site == (False, False, False, True)
    assert bvh.channels[2] == ("Zrotation", "Xrotation", "Yrotation")
    assert bvh.motion.shape == (5, 12) and bvh.fps == 2.0
    np.testing.assert_allclose(bvh_positions(bvh), TINY_EXPECTED, atol=1e-12)


def test_read_bvh_tiny(tmp_path: Path) -> None:
    (tmp_path / "tiny_01.bvh").write_text(TINY_BVH)
    (t,) = read_bvh(
        tmp_path, fps=2.0, scale=0.5, split_map={"tiny_01": "val"}, include_end_sites=True
    )
    # b (zero offset) dropped, its End Site re-linked to a; Y-up -> Z-up: (x, y, z) -> (x, -z, y)
    assert t.skeleton.joint_names == ("root", "a", "b_end")
    assert t.skeleton.parents == (-1, 0, 1)
    e = TINY_EXPECTED[:, [0, 1, 3]] * 0.5
    np.testing.assert_allclose(
        t.human, np.stack([e[..., 0], -e[..., 2], e[..., 1]], -1), atol=1e-6
    )
    assert (t.split, t.subject, t.trial_id, t.robot) == ("val", "tiny", "tiny_01", None)
    (full,) = read_bvh(tmp_path, fps=2.0, drop_duplicate_joints=False, split_map={})
    assert full.skeleton.joint_names == ("root", "a", "b") and full.split == "train"
    (sel,) = read_bvh(tmp_path, fps=2.0, joints=["root", "b"], split_map={})
    assert sel.skeleton.parents == (-1, 0)
    (up,) = read_bvh(tmp_path, fps=4.0, split_map={})
    assert up.n_frames == 9 and up.meta["upsampled"]


def test_bvh_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not found"):
        read_bvh(tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match="no .bvh files"):
        read_bvh(tmp_path)
    (tmp_path / "x.bvh").write_text(TINY_BVH)
    with pytest.raises(ValueError, match=r"unknown joints: \['nose'\]; available: \["):
        read_bvh(tmp_path, joints=["root", "nose"], split_map={})
    bad_number = TINY_BVH.replace("1 2 3 90", "1 2 3x 90")
    with pytest.raises(ValueError, match=r"<bvh>:25: malformed number '3x'"):
        parse_bvh(bad_number)
    with pytest.raises(ValueError, match="declares 6 frames but has 5"):
        parse_bvh(TINY_BVH.replace("Frames: 5", "Frames: 6"))
    with pytest.raises(ValueError, match="expected 12 channels"):
        parse_bvh(TINY_BVH.replace("0 0 0 0 0 0 90 0 0 0 0 0", "0 0 0 0 0 0 90 0 0 0 0"))
    with pytest.raises(ValueError, match="malformed number 'abc'"):
        parse_bvh(TINY_BVH.replace("OFFSET 1 0 0", "OFFSET 1 abc 0"))
    with pytest.raises(ValueError, match="unknown channels"):
        parse_bvh(TINY_BVH.replace("Xrotation Yrotation Zrotation", "Xrotation Yrotation Wrot"))
    with pytest.raises(ValueError, match="no MOTION"):
        parse_bvh(TINY_BVH.split("MOTION")[0])
    with pytest.raises(ValueError, match="unclosed"):
        parse_bvh(TINY_BVH.replace("}\nMOTION", "MOTION"))


def test_bvh_cmu() -> None:
    _need(CMU)
    trials = read_bvh(str(CMU), fps=60.0)
    assert [(t.trial_id, t.split, t.n_frames) for t in trials] == [
        ("131_01", "train", 497),
        ("131_02", "val", 624),
        ("131_03", "test", 551),
    ]
    t = trials[0]
    names, parents = t.skeleton.joint_names, t.skeleton.parents
    assert t.skeleton.n_joints == 21 and "LHipJoint" not in names and "lhand" not in names
    h = t.human.astype(np.float64)
    bones = np.linalg.norm(h[:, 1:] - h[:, list(parents[1:])], axis=-1)  # (T, J-1)
    assert bones.std(axis=0).max() < 1e-4
    feet = h[:, [names.index("LeftToe"), names.index("RightToe")], 2].max(axis=1)
    assert (h[:, names.index("Head"), 2] > feet + 0.5).all()
    assert 2.0 < np.linalg.norm(h[-1, 0, :2] - h[0, 0, :2]) < 3.2  # the walk covers ~2.6 m
    # the Y-up -> Z-up rotation keeps handedness: the left hip is on the walker's left
    lr = h[:, names.index("LeftHip"), :2] - h[:, names.index("RightHip"), :2]
    fwd = (h[:, names.index("LeftToe")] - h[:, names.index("LeftAnkle")])[:, :2]
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=-1)  # z x forward
    assert np.mean(np.sum(left * lr, axis=-1) > 0) > 0.9
    # 120 -> 60 Hz is exact decimation
    (native,) = read_bvh(str(CMU / "131_01.bvh"), fps=120.0)
    np.testing.assert_array_equal(native.human[::2], t.human)


# ---------------------------------------------------------------------------------------------
# KTH sample
# ---------------------------------------------------------------------------------------------


def test_kth_real() -> None:
    _need(KTH)
    (t,) = read_kth(str(KTH))
    assert t.human.shape == (401, 13, 3) and t.robot.shape == (401, 13, 3)
    assert t.human[:, 4, 2].mean() > t.human[:, 0, 2].mean()  # head above hip: z up


def test_kth_missing(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not found"):
        read_kth(tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match="taker_hip_pose_saved.csv"):
        read_kth(tmp_path)
