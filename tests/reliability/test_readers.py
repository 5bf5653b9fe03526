"""Bad input to the npz, handover and KTH readers: every failure is a ValueError naming the file.

Deterministic cases first (each failed on the old code: an unnamed error, a wrong exception type,
or no error at all), then hypothesis fuzz tests on synthetic files written to temporary folders:
random bytes, truncations and byte flips of valid files, and fuzzed manifest ``file`` entries.
Tests on the real handover data skip when ``<workspace>/shared/data`` is absent.
"""

from __future__ import annotations

import io
import json
import pickle
import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prediflow.data.readers.handover import read_handover
from prediflow.data.readers.kth import KTH_SEGMENTS, read_kth
from prediflow.data.readers.npz import read_npz
from prediflow.data.trial import Skeleton, Trial, save_trial_dir

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
HANDOVER = SHARED / "dynamic_handover_h2h"
SKEL = Skeleton("toy", ("root", "a", "b"), (-1, 0, 1))
FUZZ = settings(
    max_examples=120,
    deadline=None,
    database=None,  # no .hypothesis/ example store in the working tree
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


# Up to 4 (position as a fraction of the length, XOR mask) byte flips.
_FLIPS = st.lists(
    st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=4
)


@contextmanager
def _tmpdir() -> Iterator[Path]:
    """A fresh folder per hypothesis example (``tmp_path`` is shared by all examples)."""
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


def _assert_valid(trials: list[Trial]) -> None:
    for t in trials:
        t.validate()
        assert t.n_frames >= 1 and np.isfinite(t.human).all()


# ---------------------------------------------------------------------------------------------
# npz: synthetic directories
# ---------------------------------------------------------------------------------------------


def _trial(tid: str = "t0", T: int = 6, events: bool = True) -> Trial:
    rng = np.random.default_rng(0)
    return Trial(
        human=rng.normal(size=(T, 3, 3)),
        fps=60.0,
        skeleton=SKEL,
        trial_id=tid,
        split="train",
        robot=rng.normal(size=(T, 2, 3)),
        robot_name="ur5e",
        keypoint_names=("base", "tool"),
        events=np.arange(T) % 2 if events else None,
        event_names=("idle", "reach") if events else None,
    )


_TEMPLATES: dict[bool, dict[str, bytes]] = {}


def _npz_dir(root: Path, compressed: bool = True) -> Path:
    """A valid two-trial directory; ``compressed=False`` rewrites t0.npz with ``np.savez``.

    The files are written once by ``save_trial_dir`` and copied as bytes afterwards (fast
    enough for one directory per hypothesis example).
    """
    if compressed not in _TEMPLATES:
        with tempfile.TemporaryDirectory() as d:
            save_trial_dir([_trial("t0"), _trial("t1", T=4)], d)
            if not compressed:
                t = _trial("t0")
                np.savez(Path(d) / "t0.npz", human=t.human, robot=t.robot, events=t.events)
            _TEMPLATES[compressed] = {p.name: p.read_bytes() for p in Path(d).iterdir()}
    root.mkdir(parents=True, exist_ok=True)
    for name, data in _TEMPLATES[compressed].items():
        (root / name).write_bytes(data)
    return root


def _manifest(root: Path) -> dict:
    return json.loads((root / "manifest.json").read_text())


def _set_file_entry(root: Path, entry: str, index: int = 0) -> None:
    m = _manifest(root)
    m["trials"][index]["file"] = entry
    (root / "manifest.json").write_text(json.dumps(m))


def _raises_naming(fn: object, name: str, match: str | None = None) -> ValueError:
    with pytest.raises(ValueError, match=match) as err:
        fn()
    assert name in str(err.value), str(err.value)
    return err.value


@pytest.mark.parametrize("events", [False, True])
def test_npz_zero_frames_is_refused(tmp_path: Path, events: bool) -> None:
    _npz_dir(tmp_path)
    arrays = {"human": np.zeros((0, 3, 3), np.float32)}
    if events:
        arrays["events"] = np.zeros((0,), np.int64)
    np.savez(tmp_path / "t0.npz", **arrays)
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", "zero frames")


@pytest.mark.parametrize("keep", [0, 1, 30, 0.5, -1])
def test_npz_truncated_archive_names_file(tmp_path: Path, keep: float) -> None:
    _npz_dir(tmp_path)
    path = tmp_path / "t0.npz"
    data = path.read_bytes()
    n = int(len(data) * keep) if isinstance(keep, float) else keep % len(data)
    path.write_bytes(data[:n])
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", "truncated or corrupt")


def test_npz_corrupt_member_names_file_and_array(tmp_path: Path) -> None:
    _npz_dir(tmp_path, compressed=False)
    path = tmp_path / "t0.npz"
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("human.npy")
    data[info.header_offset + 30 + len(info.filename) + 200] ^= 0xFF  # inside human's data
    path.write_bytes(bytes(data))
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", r"array 'human.*Bad CRC")


def test_npz_pickled_content_is_refused_without_running_it(tmp_path: Path) -> None:
    _npz_dir(tmp_path)
    marker = tmp_path / "pwned"
    evil = f"cos\nsystem\n(S'touch {marker}'\ntR.".encode()
    (tmp_path / "t0.npz").write_bytes(evil)
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", "pickled")
    objects = np.empty(6, dtype=object)
    np.savez(tmp_path / "t0.npz", human=objects)  # an object array is stored pickled
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", "allow_pickle")
    assert not marker.exists()


def test_npz_single_npy_is_refused(tmp_path: Path) -> None:
    _npz_dir(tmp_path)
    buf = io.BytesIO()
    np.save(buf, np.zeros((4, 3, 3)))
    (tmp_path / "t0.npz").write_bytes(buf.getvalue())
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", "single .npy")


@pytest.mark.parametrize(
    ("arrays", "match"),
    [
        ({"robot": np.zeros((4, 2, 3))}, "no 'human' array"),
        ({"human": np.zeros((4, 3))}, r"human must be \(T, J, 3\)"),
        ({"human": np.zeros((4, 5, 3))}, "5 joints"),
        ({"human": np.full((4, 3, 3), "x")}, "real array, got dtype <U1"),
        ({"human": np.zeros((4, 3, 3)), "events": np.zeros(4)}, "integer array"),
        ({"human": np.zeros((4, 3, 3)), "robot": np.zeros((5, 2, 3))}, "robot must be"),
        ({"human": np.full((4, 3, 3), np.nan)}, "NaN"),
        ({"human": np.full((4, 3, 3), 1e300)}, "NaN/inf"),
        ({"human": np.zeros((4, 3, 3)), "events": np.full(4, 7)}, "event label outside"),
    ],
    ids=[
        "no_human",
        "human_2d",
        "wrong_joints",
        "human_str",
        "events_float",
        "robot_length",
        "nan",
        "float32_overflow",
        "event_label",
    ],  # fmt: skip
)
def test_npz_bad_array_names_file(tmp_path: Path, arrays: dict, match: str) -> None:
    _npz_dir(tmp_path)
    np.savez(tmp_path / "t0.npz", **arrays)
    _raises_naming(lambda: read_npz(tmp_path), "t0.npz", match)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda m: m.update(trials="t0.npz"), "non-empty list"),
        (lambda m: m.update(trials=[]), "non-empty list"),
        (lambda m: m["trials"][0].pop("trial_id"), "needs a non-empty trial_id"),
        (lambda m: m["trials"][0].pop("file"), "has no 'file' entry"),
        (lambda m: m["trials"][1].update(trial_id="t0"), "duplicate trial_id 't0'"),
        (lambda m: m["trials"][0].update(file=3), "must be a non-empty relative path"),
        (lambda m: m["trials"][0].update(meta=[1]), "meta must be an object"),
        (lambda m: m.update(fps="60"), "fps must be a finite number"),
        (lambda m: m.update(fps=0), "fps must be > 0"),
        (lambda m: m["skeleton"].update(parents=[-1, 0]), "invalid skeleton"),
        (lambda m: m["skeleton"].pop("joint_names"), "skeleton must be"),
        (lambda m: m.update(robot={"keypoint_names": 3}), "robot must be null"),
        (lambda m: m.update(format="prediflow-trials/9"), "unsupported format"),
    ],
    ids=[
        "trials_str",
        "trials_empty",
        "no_trial_id",
        "no_file",
        "duplicate_id",
        "file_int",
        "meta_list",
        "fps_str",
        "fps_zero",
        "skeleton_parents",
        "skeleton_keys",
        "robot",
        "format",
    ],  # fmt: skip
)
def test_npz_bad_manifest_names_manifest(tmp_path: Path, edit: object, match: str) -> None:
    _npz_dir(tmp_path)
    m = _manifest(tmp_path)
    edit(m)
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    _raises_naming(lambda: read_npz(tmp_path), "manifest.json", match)
    (tmp_path / "manifest.json").write_bytes(b"\xff\xfe{")
    _raises_naming(lambda: read_npz(tmp_path), "manifest.json", "cannot read")


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "symlink", "symlink_dir"])
def test_npz_manifest_entry_outside_root_is_refused(tmp_path: Path, kind: str) -> None:
    root = _npz_dir(tmp_path / "data")
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(root / "t0.npz", outside / "t0.npz")  # a valid archive the old code loaded
    if kind == "dotdot":
        entry = "../outside/t0.npz"
    elif kind == "absolute":
        entry = str(outside / "t0.npz")
    elif kind == "symlink":
        (root / "link.npz").symlink_to(outside / "t0.npz")
        entry = "link.npz"
    else:
        (root / "linkdir").symlink_to(outside, target_is_directory=True)
        entry = "linkdir/t0.npz"
    _set_file_entry(root, entry)
    err = _raises_naming(lambda: read_npz(root), repr(entry))
    assert "manifest.json" in str(err)


def test_npz_symlink_inside_root_is_allowed(tmp_path: Path) -> None:
    root = _npz_dir(tmp_path / "data")
    (root / "sub").mkdir()
    (root / "t0.npz").rename(root / "sub" / "real.npz")
    (root / "alias.npz").symlink_to(Path("sub") / "real.npz")
    _set_file_entry(root, "alias.npz")
    trials = read_npz(root)
    assert [t.trial_id for t in trials] == ["t0", "t1"] and trials[0].n_frames == 6


def test_npz_missing_file_and_directory_entry(tmp_path: Path) -> None:
    _npz_dir(tmp_path)
    (tmp_path / "t1.npz").unlink()
    with pytest.raises(FileNotFoundError, match="t1.npz"):
        read_npz(tmp_path)
    (tmp_path / "t1.npz").mkdir()
    _raises_naming(lambda: read_npz(tmp_path), "t1.npz", "not a regular file")


# -- fuzz (a): random bytes, truncations and byte flips of a valid archive ----------------------


def _valid_npz_bytes(compressed: bool) -> bytes:
    with _tmpdir() as d:
        return (_npz_dir(d, compressed) / "t0.npz").read_bytes()


def _read_npz_bytes(data: bytes) -> None:
    """Write ``data`` as t0.npz of a valid directory: valid trials or ValueError naming it."""
    with _tmpdir() as d:
        _npz_dir(d)
        (d / "t0.npz").write_bytes(data)
        try:
            trials = read_npz(d)
        except ValueError as err:
            assert "t0.npz" in str(err), str(err)
        else:
            _assert_valid(trials)


@FUZZ
@given(
    prefix=st.sampled_from([b"", b"PK\x03\x04", b"\x93NUMPY\x01\x00", b"\x80\x04"]),
    body=st.binary(max_size=600),
)
def test_fuzz_npz_random_bytes(prefix: bytes, body: bytes) -> None:
    _read_npz_bytes(prefix + body)


@FUZZ
@given(compressed=st.booleans(), cut=st.floats(0.0, 1.0, exclude_max=True))
def test_fuzz_npz_truncation(compressed: bool, cut: float) -> None:
    data = _valid_npz_bytes(compressed)
    _read_npz_bytes(data[: int(cut * len(data))])


@FUZZ
@given(
    compressed=st.booleans(),
    flips=_FLIPS,
)
def test_fuzz_npz_byte_flips(compressed: bool, flips: list[tuple[float, int]]) -> None:
    data = bytearray(_valid_npz_bytes(compressed))
    for where, xor in flips:
        data[int(where * len(data))] ^= xor
    _read_npz_bytes(bytes(data))


# -- fuzz (b): manifest entries that leave the data folder ---------------------------------------

_NAME = st.sampled_from(["t0.npz", "a", "sub", ".", "x.npz", "..."])
_SEP = st.sampled_from(["/", "\\"])


@st.composite
def _dotdot_entry(draw: st.DrawFn) -> str:
    parts = draw(st.lists(_NAME, max_size=3))
    parts.insert(draw(st.integers(0, len(parts))), "..")
    tail = st.sampled_from(["..", *draw(st.lists(_NAME, max_size=2))])
    parts += draw(st.lists(tail, max_size=2))
    return draw(_SEP).join(parts)


@st.composite
def _absolute_entry(draw: st.DrawFn) -> str:
    rest = draw(_SEP).join(draw(st.lists(_NAME, max_size=3)))
    anchor = draw(st.sampled_from(["/", "//", "C:\\", "C:", "c:/", "\\\\srv\\share\\", "\\"]))
    return anchor + rest


@FUZZ
@given(entry=st.one_of(_dotdot_entry(), _absolute_entry()))
def test_fuzz_npz_manifest_traversal_refused(entry: str) -> None:
    with _tmpdir() as d:
        root = _npz_dir(d / "data")
        _set_file_entry(root, entry)
        with pytest.raises(ValueError) as err:
            read_npz(root)
        assert "manifest.json" in str(err.value) and repr(entry) in str(err.value)


@FUZZ
@given(
    name=st.text(st.characters(categories=["L", "N"]), min_size=1, max_size=8),
    target=st.sampled_from(["file", "dir", "root_parent", "dangling", "chain"]),
    index=st.integers(0, 1),
)
def test_fuzz_npz_manifest_symlink_outside_refused(name: str, target: str, index: int) -> None:
    with _tmpdir() as d:
        root = _npz_dir(d / "data")
        outside = d / "outside"
        outside.mkdir()
        shutil.copy(root / "t0.npz", outside / "t0.npz")
        link = root / f"l_{name}"
        entry = link.name
        if target == "file":
            link.symlink_to(outside / "t0.npz")
        elif target == "dir":
            link.symlink_to(outside, target_is_directory=True)
            entry = f"{link.name}/t0.npz"
        elif target == "root_parent":
            link.symlink_to(d, target_is_directory=True)
            entry = f"{link.name}/outside/t0.npz"
        elif target == "dangling":
            link.symlink_to(outside / "missing.npz")
        else:  # link -> link inside root -> outside file
            (root / "hop.npz").symlink_to(outside / "t0.npz")
            link.symlink_to("hop.npz")
        _set_file_entry(root, entry, index)
        with pytest.raises(ValueError, match="outside the data folder") as err:
            read_npz(root)
        assert repr(entry) in str(err.value)


# ---------------------------------------------------------------------------------------------
# handover: synthetic pickles in the dataset's format (dict of float64 arrays, protocol 4)
# ---------------------------------------------------------------------------------------------


def _handover_dict(T: int = 4, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "pose_receiver": rng.normal(size=(T, 34, 3)),
        "pose_giver": rng.normal(size=(T, 34, 3)),
        "pose_object": rng.normal(size=(T, 3)),
        "quat_object": rng.normal(size=(T, 4)),
    }


def _handover_dir(root: Path, first: bytes | None = None, n: int = 2) -> Path:
    """``root/whole_motions`` with ``n`` valid pickles; ``first`` replaces motion_normal_0."""
    folder = root / "whole_motions"
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        (folder / f"motion_normal_{i}.pkl").write_bytes(pickle.dumps(_handover_dict(seed=i), 4))
    if first is not None:
        (folder / "motion_normal_0.pkl").write_bytes(first)
    return root


def _with_receiver(value: object) -> bytes:
    d = _handover_dict()
    d["pose_receiver"] = value
    return pickle.dumps(d, protocol=4)


@pytest.mark.parametrize("keep", [0, 1, 2, 0.5, -1])
def test_handover_truncated_pickle_names_file(tmp_path: Path, keep: float) -> None:
    data = pickle.dumps(_handover_dict(), protocol=4)
    n = int(len(data) * keep) if isinstance(keep, float) else keep % len(data)
    _handover_dir(tmp_path, data[:n])
    _raises_naming(lambda: read_handover(tmp_path), "motion_normal_0.pkl", "truncated|refused")


@pytest.mark.parametrize(
    ("first", "match"),
    [
        (_with_receiver(np.full((4, 34, 3), "a")), "real numeric array, got dtype <U1"),
        (_with_receiver(np.array([[1], [2, 3]], dtype=object)), "got dtype object"),
        (_with_receiver([[0.0] * 3] * 34), "must be a NumPy array, got list"),
        (_with_receiver(np.full((4, 34, 3), 1e300)), "beyond the float32 range"),
        (_with_receiver(np.zeros((0, 34, 3))), r"\(T >= 2, 34, 3\)"),
        (_with_receiver(np.zeros((4, 34, 3), dtype=complex)), "dtype complex128"),
        (pickle.dumps({1: 0, "pose_giver": 0}, protocol=4), "missing key 'pose_receiver'"),
        (b"", "truncated or corrupt pickle"),
    ],
    ids=["str", "object", "list", "huge", "zero_frames", "complex", "no_receiver", "empty"],
)
def test_handover_bad_content_names_file(tmp_path: Path, first: bytes, match: str) -> None:
    _handover_dir(tmp_path, first)
    _raises_naming(lambda: read_handover(tmp_path), "motion_normal_0.pkl", match)


def test_handover_unreadable_entry_names_file(tmp_path: Path) -> None:
    folder = _handover_dir(tmp_path) / "whole_motions"
    (folder / "motion_normal_0.pkl").unlink()
    (folder / "motion_normal_0.pkl").mkdir()
    _raises_naming(lambda: read_handover(tmp_path), "motion_normal_0.pkl", "cannot read")
    (folder / "motion_normal_0.pkl").rmdir()
    (folder / "motion_normal_0.pkl").symlink_to(tmp_path / "gone.pkl")  # dangling
    _raises_naming(lambda: read_handover(tmp_path), "motion_normal_0.pkl", "cannot read")


@pytest.mark.parametrize("fps", [0.0, -30.0, float("nan"), float("inf")])
def test_handover_bad_fps(tmp_path: Path, fps: float) -> None:
    _handover_dir(tmp_path)
    with pytest.raises(ValueError, match="fps must be"):
        read_handover(tmp_path, fps=fps)


# -- fuzz (c): the handover reader on corrupted and random pickles -------------------------------

_VALID_PKL = pickle.dumps(_handover_dict(), protocol=4)


def _read_handover_bytes(data: bytes) -> None:
    with _tmpdir() as d:
        _handover_dir(d, data)
        try:
            trials = read_handover(d, fps=60.0)
        except ValueError as err:
            assert "motion_normal_0.pkl" in str(err), str(err)
        else:
            _assert_valid(trials)
            assert all(t.human.shape[1:] == (34, 3) for t in trials)


@FUZZ
@given(
    prefix=st.sampled_from([b"", b"\x80\x04\x95", _VALID_PKL[:40]]), body=st.binary(max_size=400)
)
def test_fuzz_handover_random_bytes(prefix: bytes, body: bytes) -> None:
    _read_handover_bytes(prefix + body)


@FUZZ
@given(cut=st.floats(0.0, 1.0, exclude_max=True))
def test_fuzz_handover_truncation(cut: float) -> None:
    _read_handover_bytes(_VALID_PKL[: int(cut * len(_VALID_PKL))])


@FUZZ
@given(flips=_FLIPS)
def test_fuzz_handover_byte_flips(flips: list[tuple[float, int]]) -> None:
    data = bytearray(_VALID_PKL)
    for where, xor in flips:
        data[int(where * len(data))] ^= xor
    _read_handover_bytes(bytes(data))


_DTYPES = st.sampled_from(["float64", "float32", "int16", "uint8", "bool", "complex64", "U2"])
_SHAPES = st.sampled_from([(4, 34, 3), (3, 34, 3), (1, 34, 3), (4, 33, 3), (4, 34), (0,), ()])
_FILL = st.sampled_from([0.5, np.nan, np.inf, 1e39, -3.0])


@st.composite
def _handover_value(draw: st.DrawFn) -> object:
    kind = draw(st.sampled_from(["array", "array", "array", "list", "none", "str", "object"]))
    if kind == "list":
        return [[0.0, 1.0, 2.0]] * draw(st.integers(0, 3))
    if kind == "none":
        return None
    if kind == "str":
        return "pose"
    shape = draw(_SHAPES)
    if kind == "object":
        return np.full(shape, 1.0, dtype=object)
    with np.errstate(all="ignore"):
        return np.full(shape, draw(_FILL)).astype(draw(_DTYPES))


@FUZZ
@given(
    obj=st.one_of(
        st.dictionaries(
            st.sampled_from(["pose_receiver", "pose_giver", "pose_object", 1, "x"]),
            _handover_value(),
            max_size=4,
        ),
        st.sampled_from([[1, 2], (1,), "text", 3, None]),
    )
)
def test_fuzz_handover_structured(obj: object) -> None:
    _read_handover_bytes(pickle.dumps(obj, protocol=4))


# -- the real data (skipped when absent) ---------------------------------------------------------


def _need_handover() -> Path:
    folder = HANDOVER / "whole_motions"
    if not folder.is_dir():
        pytest.skip(f"shared handover dataset not available at {HANDOVER}")
    return folder


def test_handover_real_files_read(tmp_path: Path) -> None:
    _need_handover()
    trials = read_handover(HANDOVER, max_files=3, include_variation=True)
    assert len(trials) == 6
    _assert_valid(trials)


def test_handover_real_file_truncated_names_file(tmp_path: Path) -> None:
    folder = _need_handover()
    data = (folder / "motion_normal_0.pkl").read_bytes()
    (tmp_path / "motion_normal_0.pkl").write_bytes(data[: len(data) // 2])
    _raises_naming(lambda: read_handover(tmp_path), "motion_normal_0.pkl", "truncated")


# ---------------------------------------------------------------------------------------------
# KTH sample: synthetic CSVs
# ---------------------------------------------------------------------------------------------


def _kth_dir(root: Path, T: int = 5) -> Path:
    folder = root / "handover_sample"
    folder.mkdir(parents=True)
    rows = "\n".join(f"{i},{i + 1},{i + 2},0,0,0,1" for i in range(T))
    for who in ("taker", "giver"):
        for seg in KTH_SEGMENTS:
            (folder / f"{who}_{seg}_pose_saved.csv").write_text(f"x,y,z,q0,q1,q2,q3\n{rows}\n")
    return folder


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"x,y,z\n1,2\n3,4,5\n", "row 2 has 2 columns"),
        (b"x,y,z\n1,2,3\n\xff\xfe,1,1\n", "cannot read as CSV"),
        (b"x,y,z\n1,2,3\n4,5,1e39\n", "float32 range"),
        (b"x,y,z\n1,2,3\n4,5,abc\n", "row 3: malformed number"),
    ],
    ids=["short_row", "not_utf8", "huge", "not_a_number"],
)
def test_kth_bad_csv_names_file(tmp_path: Path, content: bytes, match: str) -> None:
    folder = _kth_dir(tmp_path)
    (folder / "taker_chest_pose_saved.csv").write_bytes(content)
    _raises_naming(lambda: read_kth(tmp_path), "taker_chest_pose_saved.csv", match)


def test_kth_synthetic_reads(tmp_path: Path) -> None:
    _kth_dir(tmp_path)
    (t,) = read_kth(tmp_path, fps=120.0)
    assert t.human.shape == (5, 13, 3) and t.robot.shape == (5, 13, 3)
