"""Windows, the Trial format and the catalog cache."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest

from prediflow.data.catalog import load_source, source_key
from prediflow.data.trial import Skeleton, Trial, load_trial_dir, save_trial_dir
from prediflow.data.windows import WindowSpec, fixed_windows, random_windows, window_starts

SKEL = Skeleton("stick", ("root", "a", "b"), (-1, 0, 1))


def make_trial(T: int, tid: str = "t0", split: str = "train", robot: bool = True) -> Trial:
    # crc32, not hash(): str hashes are salted per process (PYTHONHASHSEED)
    rng = np.random.default_rng(zlib.crc32(tid.encode()))
    return Trial(
        human=rng.normal(size=(T, 3, 3)).astype(np.float32),
        fps=60.0,
        skeleton=SKEL,
        trial_id=tid,
        split=split,
        robot=rng.normal(size=(T, 2, 3)).astype(np.float32) if robot else None,
        robot_name="arm" if robot else None,
        keypoint_names=("base", "tip") if robot else None,
    )


def toy_source(n: int = 3, T: int = 200) -> list[Trial]:
    """A source callable for the catalog tests (importable by Hydra's ``_target_``)."""
    return [make_trial(T, f"t{i}", ("train", "val", "test")[i % 3]) for i in range(n)]


# ---------------------------------------------------------------------------------- windows
def test_window_spec_from_seconds() -> None:
    spec = WindowSpec.from_seconds(0.5, 2.0, 60.0)
    assert (spec.t_obs, spec.t_pred, spec.total) == (30, 120, 150)
    assert WindowSpec.from_seconds(0.5, 2.0, 30.0).total == 75


def test_window_starts_include_last_valid_start() -> None:
    assert window_starts(10, 4, 3).tolist() == [0, 3, 6]  # 6 = T - window is valid
    assert window_starts(3, 4, 1).tolist() == []


def test_windows_never_straddle_trials() -> None:
    trials = [make_trial(160, "a"), make_trial(300, "b"), make_trial(100, "c")]
    fixed = fixed_windows(trials, 150, 30)
    assert set(fixed[:, 0].tolist()) == {0, 1}  # trial c is too short
    rnd = random_windows(trials, 150, 2000, np.random.default_rng(0))
    for ti, s in rnd:
        assert s >= 0 and s + 150 <= trials[ti].n_frames
    # uniform over valid starts: trial b has 151 of the 162 valid starts
    share_b = (rnd[:, 0] == 1).mean()
    assert abs(share_b - 151 / 162) < 0.03
    again = random_windows(trials, 150, 2000, np.random.default_rng(0))
    assert np.array_equal(rnd, again)


# ---------------------------------------------------------------------------------- trials
def test_trial_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="NaN"):
        bad = np.zeros((10, 3, 3), dtype=np.float32)
        bad[4, 1, 2] = np.nan
        Trial(bad, 60.0, SKEL, "x")
    with pytest.raises(ValueError, match="joints"):
        Trial(np.zeros((10, 4, 3)), 60.0, SKEL, "x")
    with pytest.raises(ValueError, match="robot must be"):
        Trial(np.zeros((10, 3, 3)), 60.0, SKEL, "x", robot=np.zeros((9, 2, 3)))
    with pytest.raises(ValueError, match="parents"):
        Skeleton("bad", ("a", "b"), (1, -1))


def test_trial_dir_round_trip(tmp_path) -> None:
    trials = toy_source()
    save_trial_dir(trials, tmp_path / "d")
    back = load_trial_dir(tmp_path / "d")
    assert [t.trial_id for t in back] == [t.trial_id for t in trials]
    for a, b in zip(trials, back, strict=True):
        assert np.array_equal(a.human, b.human) and np.array_equal(a.robot, b.robot)
        assert a.split == b.split and a.skeleton == b.skeleton


def test_trial_dir_errors(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="manifest"):
        load_trial_dir(tmp_path)
    save_trial_dir(toy_source(), tmp_path / "d")
    (tmp_path / "d" / "t1.npz").unlink()
    with pytest.raises(FileNotFoundError, match="t1.npz"):
        load_trial_dir(tmp_path / "d")
    (tmp_path / "d" / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_trial_dir(tmp_path / "d")


def test_catalog_caches_by_source_config(tmp_path) -> None:
    src = {"_target_": "tests.data.test_foundation.toy_source", "n": 3, "T": 180}
    first = load_source(src, tmp_path, "toy")
    folder = tmp_path / f"toy-{source_key(src)}"
    assert (folder / "manifest.json").is_file()
    assert json.loads((folder / "source.json").read_text())["T"] == 180
    again = load_source(src, tmp_path, "toy")
    assert np.array_equal(first[0].human, again[0].human)
    other = dict(src, T=170)
    assert source_key(other) != source_key(src)
    assert load_source(other, tmp_path, "toy")[0].n_frames == 170
