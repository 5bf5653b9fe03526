"""Handover phases (prediflow.data.readers.handover_phases) and the handover reader's options.

Hand-computed synthetic recordings first, then the shared recordings when
``<workspace>/shared/data/dynamic_handover_h2h`` exists (skipped otherwise: research-only data).
"""

from __future__ import annotations

import pickle
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from prediflow.data.datamodule import HRCDataModule
from prediflow.data.events import PRIORITY, window_group
from prediflow.data.readers.handover import (
    HANDOVER_FPS,
    load_pickle_restricted,
    read_handover,
)
from prediflow.data.readers.handover_phases import (
    HAND_JOINTS,
    PHASE_NAMES,
    nearest_hand_distance,
    object_usable,
    phase_labels,
    transfer_frame,
)
from tests.conftest import SHARED_DATA

HANDOVER = SHARED_DATA / "dynamic_handover_h2h"
READER = "prediflow.data.readers.handover.read_handover"


def walk_past(T: int = 31) -> dict[str, np.ndarray]:
    """A recording whose transfer frame is worked out by hand.

    Every giver joint sits at (0, 0, 1); the object at (0.2 + 0.01 t, 0, 1) (t = frame); every
    receiver joint at (2 - 0.1 t, 0, 1). The giver's hand is 0.2 + 0.01 t from the object, the
    receiver's |1.8 - 0.11 t|: the receiver is nearer from t > 1.6 / 0.12 = 13.3, i.e. frame 14
    (0.26 m against 0.34 m; frame 13: 0.37 against 0.33).
    """
    t = np.arange(T, dtype=np.float64)
    giver = np.broadcast_to([0.0, 0.0, 1.0], (T, 34, 3)).copy()
    obj = np.stack([0.2 + 0.01 * t, np.zeros(T), np.ones(T)], axis=1)  # (T, 3)
    receiver = np.zeros((T, 34, 3))
    receiver[..., 0] = (2.0 - 0.1 * t)[:, None]
    receiver[..., 2] = 1.0
    return {"pose_receiver": receiver, "pose_giver": giver, "pose_object": obj}


def write_pickles(folder: Path, recordings: dict[str, dict]) -> None:
    """``<folder>/whole_motions/<name>.pkl`` per recording (protocol 4, as the real files)."""
    (folder / "whole_motions").mkdir(parents=True, exist_ok=True)
    for name, data in recordings.items():
        (folder / "whole_motions" / f"{name}.pkl").write_bytes(pickle.dumps(data, protocol=4))


# --------------------------------------------------------------------------- pure functions
def test_nearest_hand_distance_takes_the_nearest_hand_joint() -> None:
    pose = np.full((2, 34, 3), 9.0)  # every non-hand joint far away
    pose[:, 0] = 0.0  # the pelvis sits on the point: not a hand, never counted
    pose[0, HAND_JOINTS[3]] = [3.0, 4.0, 0.0]  # RIGHT_HAND at 5 m
    pose[1, HAND_JOINTS[0]] = [0.0, 0.0, 2.0]  # LEFT_WRIST at 2 m
    d = nearest_hand_distance(pose, np.zeros((2, 3)))
    np.testing.assert_allclose(d, [5.0, 2.0])


def test_object_usable_refuses_missing_non_finite_and_frozen_tracks() -> None:
    moving = np.stack([np.linspace(0, 0.3, 10), np.zeros(10), np.ones(10)], axis=1)
    assert object_usable(moving, 10)
    assert not object_usable(None, 10)
    assert not object_usable(moving, 11)  # another length
    assert not object_usable(moving[:, :2], 10)
    nan = moving.copy()
    nan[3, 1] = np.nan
    assert not object_usable(nan, 10)
    frozen = np.ones((10, 3)) + np.linspace(0, 0.04, 10)[:, None]  # spans 4 cm < 5 cm
    assert not object_usable(frozen, 10)


def test_transfer_frame_is_when_the_receiver_gets_nearer_to_the_object() -> None:
    rec = walk_past()
    frame, ref = transfer_frame(rec["pose_receiver"], rec["pose_giver"], rec["pose_object"])
    assert (frame, ref) == (14, "object")


def test_transfer_frame_falls_back_to_the_closest_hands() -> None:
    rec = walk_past()
    # Receiver at x = 2 - 0.1 t, giver at 0: the hands are closest at t = 20 (x = 0).
    assert transfer_frame(rec["pose_receiver"], rec["pose_giver"], None) == (20, "hands")
    frozen = np.ones((31, 3))
    assert transfer_frame(rec["pose_receiver"], rec["pose_giver"], frozen) == (20, "hands")
    # A usable object the receiver never gets nearer to than the giver, who holds it 5 m off the
    # receiver's line: the hands decide, closest at t = 20 again.
    giver = rec["pose_giver"].copy()
    giver[..., 1] = 5.0
    t = np.arange(31.0)
    held = np.stack([0.01 * t, np.full(31, 5.0), np.ones(31)], axis=1)  # (T, 3), moves 0.3 m
    assert transfer_frame(rec["pose_receiver"], giver, held) == (20, "hands")


def test_transfer_frame_refuses_mismatched_skeletons() -> None:
    rec = walk_past()
    with pytest.raises(ValueError, match=r"both be \(T, 34, 3\)"):
        transfer_frame(rec["pose_receiver"][:, :20], rec["pose_giver"][:, :20], None)
    with pytest.raises(ValueError, match=r"both be \(T, 34, 3\)"):
        transfer_frame(rec["pose_receiver"], rec["pose_giver"][:30], None)


def test_phase_labels_by_time_with_the_window_ends_included() -> None:
    # frames at 0, 0.5, ..., 3 s; transfer at 1.5 s +- 0.5 s covers 1, 1.5 and 2 s
    np.testing.assert_array_equal(phase_labels(7, 2.0, 1.5, 0.5), [0, 0, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(phase_labels(7, 2.0, 1.5, 0.0), [0, 0, 0, 1, 2, 2, 2])
    # 60 Hz frames of a 30 Hz moment: 0.3 s +- 0.1 s = frames 12..24 (0.2 s .. 0.4 s)
    labels = phase_labels(40, 60.0, 9 / 30, 0.1)
    assert np.flatnonzero(labels == 1).tolist() == list(range(12, 25))
    assert labels.dtype == np.int64 and labels[:12].max() == 0 and labels[25:].min() == 2
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="phase window"):
            phase_labels(5, 30.0, 0.1, bad)


def test_a_window_takes_the_phase_of_most_of_its_predicted_frames() -> None:
    """No phase is a prioritised interaction label, so the majority decides (ties: earlier)."""
    assert not set(PHASE_NAMES) & set(PRIORITY)
    approach, transfer, retreat = 0, 1, 2
    future = np.array([approach] * 30 + [transfer] * 60 + [retreat] * 30)
    assert window_group(future, PHASE_NAMES) == "transfer"
    future = np.array([transfer] * 40 + [retreat] * 80)
    assert window_group(future, PHASE_NAMES) == "retreat"  # 40 transfer frames do not win
    future = np.array([approach] * 60 + [transfer] * 60)
    assert window_group(future, PHASE_NAMES) == "approach"
    # hrc_sim's labels are prioritised: 20 handover frames of 120 define the window
    names = ("idle", "handover_h2r")
    assert window_group(np.array([0] * 100 + [1] * 20), names) == "handover_h2r"


# --------------------------------------------------------------------------- reader options
def test_reader_attaches_phases_at_the_output_rate(tmp_path: Path) -> None:
    write_pickles(tmp_path, {"motion_normal_0": walk_past()})
    (trial,) = read_handover(tmp_path, fps=60.0, phases=True, phase_window_seconds=0.1)
    assert trial.event_names == PHASE_NAMES
    assert trial.events.shape == (trial.n_frames,) == (61,)
    assert trial.meta["transfer_frame"] == 14 and trial.meta["phase_reference"] == "object"
    assert trial.meta["transfer_s"] == pytest.approx(14 / HANDOVER_FPS)
    # 14/30 s +- 0.1 s at 60 Hz: frames 22..34 (0.3667 s .. 0.5667 s)
    assert np.flatnonzero(trial.events == 1).tolist() == list(range(22, 35))
    (native,) = read_handover(tmp_path, fps=30.0, phases=True, phase_window_seconds=0.1)
    np.testing.assert_array_equal(native.events, trial.events[::2])  # same moment, same labels
    (plain,) = read_handover(tmp_path)
    assert plain.events is None and plain.event_names is None and "transfer_s" not in plain.meta


def test_reader_phases_without_an_object_use_the_hands(tmp_path: Path) -> None:
    rec = walk_past()
    del rec["pose_object"]
    write_pickles(tmp_path, {"motion_normal_0": rec})
    (trial,) = read_handover(tmp_path, fps=30.0, phases=True)
    assert trial.meta["phase_reference"] == "hands" and trial.meta["transfer_frame"] == 20
    read_handover(tmp_path)  # without phases the object is not needed


def test_ood_split_takes_every_variation_file_and_keeps_the_normal_splits(tmp_path) -> None:
    rec = walk_past()
    write_pickles(tmp_path, {f"motion_normal_{i}": rec for i in range(10)})
    write_pickles(tmp_path, {f"motion_variation_{i}": rec for i in range(4)})
    normal = [t.split for t in read_handover(tmp_path, fps=30.0)]
    mixed = read_handover(tmp_path, fps=30.0, include_variation=True)
    ood = read_handover(tmp_path, fps=30.0, include_variation=True, variation_split="ood")
    assert [t.split for t in mixed[:10]] == [t.split for t in ood[:10]] == normal
    assert "ood" not in {t.split for t in mixed}
    assert [t.split for t in ood[10:]] == ["ood"] * 4
    assert [t.meta["kind"] for t in ood[10:]] == ["variation"] * 4
    with pytest.raises(ValueError, match="variation_split must be one of"):
        read_handover(tmp_path, include_variation=True, variation_split="held_out")
    with pytest.raises(ValueError, match="include_variation=true"):
        read_handover(tmp_path, variation_split="ood")
    with pytest.raises(ValueError, match="phase_window_seconds"):
        read_handover(tmp_path, phases=True, phase_window_seconds=-1.0)


def test_the_datamodule_serves_ood_windows_with_their_phases(tmp_path: Path) -> None:
    rec = walk_past(T=120)  # 4 s at 30 Hz: windows of 2.5 s fit
    write_pickles(tmp_path, {f"motion_normal_{i}": rec for i in range(10)})
    write_pickles(tmp_path, {f"motion_variation_{i}": rec for i in range(2)})
    source = {"_target_": READER, "root": str(tmp_path), "fps": 30.0}
    ood = {**source, "include_variation": True, "variation_split": "ood", "phases": True}
    required = ["train", "val", "test", "ood"]
    dm = HRCDataModule("handover", ood, None, 30.0, stride_seconds=0.5, required_splits=required)
    dm.setup()
    ood_ids = [t.trial_id for t in dm.split_trials("ood")]
    assert ood_ids == ["motion_variation_0", "motion_variation_1"]
    assert not {t.split for t in dm.split_trials("train")} & {"ood"}
    # 120 frames, windows of 15 + 60 frames every 15: starts 0, 15, 30, 45 per recording.
    assert len(dm.eval_dataset("ood")) == 8
    # transfer at 14/30 s +- 0.5 s = frames 0..29; a future of frames s+15 .. s+74
    assert dm.groups("ood") == ["retreat"] * 8
    from prediflow.data.describe import describe

    row = describe(dm, with_checks=False)["splits"]["ood"]
    assert row["trials"] == 2 and row["windows"] == 8 and row["event_windows"] == {"retreat": 8}
    plain = HRCDataModule("handover", source, None, 30.0, required_splits=required)
    with pytest.raises(ValueError, match=r"no 'ood' trials \(.*variation_split=ood"):
        plain.setup()


# --------------------------------------------------------------------------- the real files
@pytest.fixture(scope="module")
def real_trials():
    if not HANDOVER.is_dir():
        pytest.skip(f"shared dataset not available at {HANDOVER}")
    return read_handover(
        HANDOVER, fps=60.0, include_variation=True, variation_split="ood", phases=True
    )


def test_real_files_have_every_phase_at_an_object_transfer(real_trials) -> None:
    """Measured on the 180 files: all three phases in each (the shortest phase 6 frames at
    60 Hz), every transfer from the object; at the transfer frame the receiver's nearer hand is
    a median 0.266 m (max 0.463 m) from the object, where it started a median 1.90 m away (the
    giver's hand is 0.28 m from it then: the object marker sits that far from a holding hand)."""
    assert len(real_trials) == 180
    splits = Counter(t.split for t in real_trials)
    assert splits == {"train": 105, "val": 23, "test": 22, "ood": 30}
    at_transfer, at_start = [], []
    for t in real_trials:
        assert (np.bincount(t.events, minlength=3) > 0).all(), t.trial_id
        assert t.meta["phase_reference"] == "object", t.trial_id
        raw = load_pickle_restricted(HANDOVER / "whole_motions" / t.meta["source_file"])
        d = nearest_hand_distance(raw["pose_receiver"], raw["pose_object"])
        at_transfer.append(d[t.meta["transfer_frame"]])
        at_start.append(d[0])
    assert 0.2 < np.median(at_transfer) < 0.32 and max(at_transfer) < 0.5
    assert np.median(at_start) > 1.5 and min(at_start) > max(at_transfer)


def test_real_files_closest_object_frame_would_mark_the_retreat(real_trials) -> None:
    """Why the transfer is not the frame of the closest receiver hand: measured, that frame is
    in the retreat in 157 of the 180 files (the receiver carries the object away)."""
    in_retreat = 0
    for t in real_trials:
        raw = load_pickle_restricted(HANDOVER / "whole_motions" / t.meta["source_file"])
        closest = int(nearest_hand_distance(raw["pose_receiver"], raw["pose_object"]).argmin())
        in_retreat += int(t.events[2 * closest] == 2)  # 30 Hz frame f is 60 Hz frame 2f
    assert in_retreat > 0.75 * len(real_trials)


def test_real_windows_of_every_evaluated_split_cover_every_phase(real_trials) -> None:
    """Window labels at the handover data's protocol (60 Hz, 0.5 + 2 s every 0.25 s), measured:
    val 31 / 74 / 54, test 11 / 72 / 69, ood 216 / 119 / 98 approach / transfer / retreat."""
    source = {
        "_target_": READER,
        "root": str(HANDOVER),
        "fps": 60.0,
        "include_variation": True,
        "variation_split": "ood",
        "phases": True,
    }
    required = ["train", "val", "test", "ood"]
    dm = HRCDataModule(
        "handover", source, None, 60.0, stride_seconds=0.25, required_splits=required
    )
    dm.setup()
    for split in ("val", "test", "ood"):
        counts = Counter(dm.groups(split))
        assert set(counts) == set(PHASE_NAMES), (split, counts)
        assert min(counts.values()) >= 10, (split, counts)
