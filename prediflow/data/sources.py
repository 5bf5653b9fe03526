"""Readers that turn recordings into :class:`~prediflow.data.trial.Trial` lists (split set).

Every reader is a plain function returning ``list[Trial]``; ``conf/data/<name>.yaml`` names one
as ``source: {_target_: prediflow.data.sources.read_...}``. What each one gives (see
``docs/data.md`` for the details and licences):

- :func:`read_npz`: a directory in the prediflow Trial format (your own HRC recordings).
- :func:`read_handover`: the human-human handover pickles (ZED BODY_34, 30 Hz, research-only).
  The receiver is the predicted human; the giver's upper body fills the ``robot`` slot.
- :func:`read_bvh`: Biovision BVH mocap (e.g. CMU subject 131), by forward kinematics.
- :func:`read_kth`: the single public KTH handover sample (OptiTrack CSV, 120 Hz).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import pickle
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath

import numpy as np

from prediflow.data.trial import FORMAT, SPLITS, Skeleton, Trial, trial_from_entry
from prediflow.ops.resample import resample

log = logging.getLogger(__name__)

# Data versions of the readers (prediflow.data.catalog.source_version): bump a reader's number when
# its output changes for the same config; dataset caches and the data signature of model files
# follow. Comment, docstring or refactoring edits need no bump.
SOURCE_VERSIONS = {"read_npz": 1, "read_handover": 1, "read_bvh": 1, "read_kth": 1}

# --------------------------------------------------------------------------------------------
# npz (the prediflow Trial format)
# --------------------------------------------------------------------------------------------


def read_npz(root: str | Path, splits: dict[str, str] | None = None) -> list[Trial]:
    """Read a Trial directory (``manifest.json`` + one ``.npz`` per trial).

    Every ``file`` entry of the manifest must be a relative path that stays inside ``root``:
    absolute paths, ``..`` components and symlinks that resolve outside ``root`` are refused.
    Archives are loaded with ``allow_pickle=False``, so a file cannot run code.

    Args:
        root: directory written by :func:`~prediflow.data.trial.save_trial_dir` or by hand.
        splits: optional ``{trial_id: split}`` overriding the manifest's splits.

    Returns:
        The trials, in manifest order.

    Raises:
        FileNotFoundError: if the manifest or a listed file is missing.
        ValueError: naming the manifest or trial file and the problem: a malformed manifest
            (bad JSON, missing key, wrong type, duplicate trial id, no trials), a ``file``
            entry outside ``root``, a truncated or corrupt archive, a missing ``human``
            array, a wrong dtype or shape, zero frames, NaN/inf; or if ``splits`` names an
            unknown trial or split.
    """
    root = Path(root)
    mpath = root / "manifest.json"
    if not mpath.is_file():
        raise FileNotFoundError(f"no manifest.json in {root} (see docs/data.md for the format)")
    manifest = _npz_manifest(mpath)
    trials = []
    for entry in manifest["trials"]:
        tid = entry["trial_id"]
        fpath = _npz_trial_path(root, entry["file"], mpath, tid)
        if not fpath.exists():
            raise FileNotFoundError(f"trial file {fpath} listed in {mpath} does not exist")
        if not fpath.is_file():
            raise ValueError(f"{fpath} (trial {tid!r} of {mpath}) is not a regular file")
        trials.append(_npz_trial(fpath, _npz_arrays(fpath), manifest, entry))
    if not splits:
        return trials
    ids = {t.trial_id for t in trials}
    unknown = sorted(set(splits) - ids)
    if unknown:
        raise ValueError(f"read_npz({root}): splits name unknown trial ids {unknown}")
    bad = {k: v for k, v in splits.items() if v not in SPLITS}
    if bad:
        raise ValueError(f"read_npz({root}): splits must be one of {SPLITS}, got {bad}")
    return [dataclasses.replace(t, split=splits.get(t.trial_id, t.split)) for t in trials]


def _why(err: BaseException) -> str:
    """``"<ExceptionType>: <message>"``, shortened, for wrapping low-level errors."""
    text = f"{type(err).__name__}: {err}"
    return text if len(text) <= 300 else text[:297] + "..."


def _is_str_list(x: object) -> bool:
    return isinstance(x, list) and all(isinstance(v, str) for v in x)


def _npz_manifest(mpath: Path) -> dict:
    """Load and check ``manifest.json``; return it with a parsed ``skeleton`` and clean entries.

    Raises:
        ValueError: naming ``mpath`` and the problem.
    """
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{mpath}: not valid JSON ({err})") from err
    except (OSError, UnicodeDecodeError, RecursionError) as err:
        raise ValueError(f"{mpath}: cannot read the manifest ({_why(err)})") from err
    if not isinstance(manifest, dict):
        raise ValueError(f"{mpath}: expected a JSON object, got {type(manifest).__name__}")
    fmt = manifest.get("format", FORMAT)
    if fmt != FORMAT:
        raise ValueError(f"{mpath}: unsupported format {fmt!r} (this reader reads {FORMAT!r})")
    for key in ("fps", "skeleton", "trials"):
        if key not in manifest:
            raise ValueError(f"{mpath}: missing key {key!r}")
    fps = manifest["fps"]
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not math.isfinite(fps):
        raise ValueError(f"{mpath}: fps must be a finite number, got {fps!r}")
    if fps <= 0:
        raise ValueError(f"{mpath}: fps must be > 0, got {fps!r}")
    sk = manifest["skeleton"]
    if (
        not isinstance(sk, dict)
        or not isinstance(sk.get("name"), str)
        or not _is_str_list(sk.get("joint_names"))
        or not isinstance(sk.get("parents"), list)
        or not all(isinstance(p, int) and not isinstance(p, bool) for p in sk["parents"])
    ):
        raise ValueError(
            f"{mpath}: skeleton must be {{'name': str, 'joint_names': [str], 'parents': [int]}}"
        )
    try:
        skeleton = Skeleton.from_dict(sk)
    except ValueError as err:
        raise ValueError(f"{mpath}: invalid skeleton ({err})") from err
    robot = manifest.get("robot")
    if robot is not None and (
        not isinstance(robot, dict)
        or not isinstance(robot.get("name"), str | None)
        or not _is_str_list(robot.get("keypoint_names", []))
    ):
        raise ValueError(
            f"{mpath}: robot must be null or {{'name': str, 'keypoint_names': [str]}}"
        )
    events = manifest.get("event_names")
    if events is not None and not _is_str_list(events):
        raise ValueError(f"{mpath}: event_names must be null or a list of strings")
    entries = manifest["trials"]
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{mpath}: trials must be a non-empty list of trial entries")
    seen: set[str] = set()
    clean = []
    for n, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise ValueError(f"{mpath}: trials[{n}] must be an object, got {entry!r:.80}")
        tid = entry.get("trial_id")
        if isinstance(tid, bool) or not isinstance(tid, str | int) or str(tid) == "":
            raise ValueError(f"{mpath}: trials[{n}] needs a non-empty trial_id, got {tid!r:.80}")
        tid = str(tid)
        if tid in seen:
            raise ValueError(f"{mpath}: duplicate trial_id {tid!r}")
        seen.add(tid)
        if "file" not in entry:
            raise ValueError(f"{mpath}: trial {tid!r} has no 'file' entry")
        for key in ("subject", "split"):
            if not isinstance(entry.get(key, ""), str):
                raise ValueError(f"{mpath}: trial {tid!r}: {key} must be a string")
        if not isinstance(entry.get("meta", {}), dict):
            raise ValueError(f"{mpath}: trial {tid!r}: meta must be an object")
        clean.append({**entry, "trial_id": tid})
    return {**manifest, "skeleton": skeleton, "trials": clean}


def _npz_trial_path(root: Path, file: object, mpath: Path, tid: str) -> Path:
    """Resolve a manifest ``file`` entry, refusing anything that leaves ``root``.

    Raises:
        ValueError: if ``file`` is not a non-empty string, is absolute (POSIX or Windows
            style), has a ``..`` component, or resolves (through symlinks) outside ``root``.
    """
    where = f"{mpath}: trial {tid!r}: file entry {file!r}"
    if not isinstance(file, str) or not file.strip():
        raise ValueError(f"{where} must be a non-empty relative path")
    if "\x00" in file:
        raise ValueError(f"{where} contains a NUL byte")
    posix, windows = PurePosixPath(file), PureWindowsPath(file)
    if posix.is_absolute() or windows.anchor:
        raise ValueError(f"{where} is an absolute path; entries must be relative to {root}")
    if ".." in posix.parts or ".." in windows.parts:
        raise ValueError(f"{where} has a '..' component; entries must stay inside {root}")
    path = root / file
    try:
        real, base = path.resolve(), root.resolve()
    except (OSError, RuntimeError) as err:  # RuntimeError: symlink loop (Python < 3.13)
        raise ValueError(f"{where} cannot be resolved ({_why(err)})") from err
    if not real.is_relative_to(base):
        raise ValueError(
            f"{where} resolves to {real}, outside the data folder {base} (symlink?); refused"
        )
    return path


def _npz_arrays(fpath: Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` archive, loaded with ``allow_pickle=False``.

    Raises:
        ValueError: naming ``fpath`` if it cannot be read, is not an ``.npz`` archive, or an
            archive member is truncated, corrupt or a pickled (object) array.
    """
    member = None
    try:
        with open(fpath, "rb") as f:
            loaded = np.load(f, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise ValueError(
                    f"{fpath}: expected an .npz archive of named arrays, got a single .npy array"
                )
            with loaded as z:
                arrays = {}
                for member in z.files:
                    arrays[member] = z[member]
                return arrays
    except ValueError as err:
        if str(err).startswith(f"{fpath}:"):
            raise
        problem = err
    except Exception as err:  # zipfile.BadZipFile, zlib.error, EOFError, OSError, ...
        problem = err
    what = "archive" if member is None else f"array {member!r} of the archive"
    raise ValueError(
        f"{fpath}: truncated or corrupt .npz ({what} cannot be read: {_why(problem)})"
    ) from problem


def _npz_trial(fpath: Path, arrays: dict[str, np.ndarray], manifest: dict, entry: dict) -> Trial:
    """Build the Trial of one archive; every problem raises ValueError naming ``fpath``."""
    if "human" not in arrays:
        raise ValueError(f"{fpath}: no 'human' array (has {sorted(arrays)})")
    kinds = {"human": "iuf", "robot": "iuf", "robot_q": "iuf", "events": "iu"}
    for key, ok in kinds.items():
        if key in arrays and arrays[key].dtype.kind not in ok:
            raise ValueError(
                f"{fpath}: {key} must be a {'real' if ok == 'iuf' else 'integer'} array, "
                f"got dtype {arrays[key].dtype}"
            )
    human = arrays["human"]
    if human.ndim != 3 or human.shape[-1] != 3:
        raise ValueError(f"{fpath}: human must be (T, J, 3), got {human.shape}")
    if human.shape[0] == 0:
        raise ValueError(f"{fpath}: zero frames (human is {human.shape}); a trial needs T >= 1")
    with np.errstate(over="ignore", invalid="ignore"):  # float32 overflow -> inf, caught below
        floats = {
            k: arrays[k].astype(np.float32) for k in ("human", "robot", "robot_q") if k in arrays
        }
    try:
        events = {"events": arrays["events"]} if "events" in arrays else {}
        return trial_from_entry({**floats, **events}, manifest, entry, manifest["skeleton"])
    except (ValueError, TypeError, OverflowError) as err:
        raise ValueError(f"{fpath}: {err}") from err


# --------------------------------------------------------------------------------------------
# Human-human handover (ZED BODY_34 pickles)
# --------------------------------------------------------------------------------------------

BODY34_JOINTS: tuple[str, ...] = (
    "PELVIS", "NAVAL_SPINE", "CHEST_SPINE", "NECK", "LEFT_CLAVICLE", "LEFT_SHOULDER",
    "LEFT_ELBOW", "LEFT_WRIST", "LEFT_HAND", "LEFT_HANDTIP", "LEFT_THUMB", "RIGHT_CLAVICLE",
    "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_WRIST", "RIGHT_HAND", "RIGHT_HANDTIP", "RIGHT_THUMB",
    "LEFT_HIP", "LEFT_KNEE", "LEFT_ANKLE", "LEFT_FOOT", "RIGHT_HIP", "RIGHT_KNEE", "RIGHT_ANKLE",
    "RIGHT_FOOT", "HEAD", "NOSE", "LEFT_EYE", "LEFT_EAR", "RIGHT_EYE", "RIGHT_EAR", "LEFT_HEEL",
    "RIGHT_HEEL",
)  # fmt: skip
# The dataset README's bones, as a tree rooted at the pelvis. BODY_34 order already puts every
# parent before its children, as Skeleton requires.
BODY34_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 2, 4, 5, 6, 7, 8, 7, 2, 11, 12, 13, 14, 15, 14,
    0, 18, 19, 20, 0, 22, 23, 24, 3, 26, 27, 27, 27, 27, 20, 24,
)  # fmt: skip
BODY34 = Skeleton("zed_body34", BODY34_JOINTS, BODY34_PARENTS)
# The giver's legs (18-25, 32, 33) are near-constant tracking failures (dataset README).
GIVER_UPPER_BODY: tuple[int, ...] = tuple(range(18)) + tuple(range(26, 32))
HANDOVER_FPS = 30.0

_NUMPY_RECONSTRUCT = {"numpy.core.multiarray", "numpy._core.multiarray"}


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler that resolves only the globals a pickled dict of NumPy arrays needs.

    Allowed: ``numpy.core.multiarray._reconstruct`` (and its NumPy 2 home
    ``numpy._core.multiarray``), ``numpy.ndarray`` and ``numpy.dtype``. Any other global (for
    example ``os.system``) raises :class:`pickle.UnpicklingError`, so a crafted file cannot
    run code.
    """

    def find_class(self, module: str, name: str) -> object:
        """Return an allowed global; refuse everything else."""
        if module in _NUMPY_RECONSTRUCT and name == "_reconstruct":
            # numpy.core is a deprecated alias of numpy._core in NumPy 2; avoid importing it.
            try:
                from numpy._core.multiarray import _reconstruct
            except ImportError:  # NumPy 1.x
                from numpy.core.multiarray import _reconstruct
            return _reconstruct
        if module == "numpy" and name == "ndarray":
            return np.ndarray
        if module == "numpy" and name == "dtype":
            return np.dtype
        raise pickle.UnpicklingError(
            f"refused to load global {module}.{name}: only numpy arrays are allowed in these "
            "pickles (numpy.core.multiarray._reconstruct, numpy.ndarray, numpy.dtype)"
        )


def load_pickle_restricted(path: str | Path) -> object:
    """Load a pickle with :class:`RestrictedUnpickler`.

    Args:
        path: the pickle file.

    Returns:
        The unpickled object.

    Raises:
        pickle.UnpicklingError: if the file references a global that is not allowed.
    """
    with open(path, "rb") as f:
        return RestrictedUnpickler(f).load()


def _split_labels(n: int, fractions: Sequence[float], rng: np.random.Generator) -> list[str]:
    """Assign ``n`` items to train/val/test by a seeded permutation and cumulative fractions."""
    order = rng.permutation(n)
    # half-up rounding of the cumulative boundaries (Python's round() would round half to even)
    b1 = int(math.floor(fractions[0] * n + 0.5 + 1e-9))
    b2 = int(math.floor((fractions[0] + fractions[1]) * n + 0.5 + 1e-9))
    labels = [""] * n
    for rank, i in enumerate(order):
        labels[i] = "train" if rank < b1 else ("val" if rank < b2 else "test")
    return labels


def _natural_key(p: Path) -> tuple:
    # motion_normal_2 before motion_normal_10
    return tuple(int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.stem))


def read_handover(
    root: str | Path = "../shared/data/dynamic_handover_h2h",
    fps: float = 60.0,
    split_fractions: Sequence[float] = (0.7, 0.15, 0.15),
    seed: int = 0,
    include_variation: bool = False,
    max_files: int | None = None,
) -> list[Trial]:
    """Read the dynamic human-human handover set (Kim et al., ICRA 2025; research-only).

    Each pickle is one Trial (``trial_id`` = file stem, ``subject`` = "unknown"): ``human`` is
    the receiver's 34 BODY_34 joints, and ``robot`` holds the giver's 24 upper-body keypoints
    (joints 0-17 and 26-31, ``robot_name`` "partner_giver"), because no robot was recorded.
    Positions stay in the recording's world frame (z up, metres; the giver stands near the
    origin): there is no robot base to re-express them in. The 30 Hz streams are linearly
    resampled to ``fps`` (``meta["upsampled"]`` says whether frames were invented).

    Files are split per file by a permutation seeded with ``seed``; the in-distribution
    ("normal") and, if included, the out-of-distribution ("variation") files are split
    separately with the same fractions, so every split gets its share of both.

    Args:
        root: dataset folder (with ``whole_motions/``) or the folder holding the ``.pkl`` files;
            a relative path is resolved against the working directory.
        fps: output frame rate in Hz.
        split_fractions: train, val, test fractions (non-negative, summing to 1).
        seed: seed of the split permutation.
        include_variation: also read the ``motion_variation_*`` files.
        max_files: read only the first ``max_files`` files of each kind (natural order), e.g.
            for tests.

    Returns:
        One Trial per file, in natural file order.

    Raises:
        FileNotFoundError: if the folder or its pickles are missing (the data is not shipped).
        ValueError: naming the file, if it cannot be read, is truncated or corrupt, is refused
            (a global other than NumPy's), lacks a key, or has a non-numeric dtype, a wrong
            shape, NaN/inf or values beyond float32; or on bad arguments (``fps``, fractions).
    """
    if (
        len(split_fractions) != 3
        or min(split_fractions) < 0
        or not math.isclose(sum(split_fractions), 1.0, abs_tol=1e-6)
    ):
        raise ValueError(
            f"split_fractions must be 3 non-negative numbers summing to 1, got {split_fractions}"
        )
    if max_files is not None and max_files < 1:
        raise ValueError(f"max_files must be >= 1 or None, got {max_files}")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
        raise ValueError(f"fps must be a number > 0, got {fps!r}")
    if not math.isfinite(fps):
        raise ValueError(f"fps must be finite, got {fps!r}")
    root = Path(root)
    folder = root / "whole_motions" if (root / "whole_motions").is_dir() else root
    if not folder.is_dir():
        raise FileNotFoundError(
            f"handover data not found at {root.resolve()}: the dynamic handover dataset is "
            "research-only and is not shipped with prediflow; see docs/data.md for how to get it"
        )
    kinds = ["normal"] + (["variation"] if include_variation else [])
    groups = {k: sorted(folder.glob(f"motion_{k}_*.pkl"), key=_natural_key) for k in kinds}
    if not groups["normal"]:
        raise FileNotFoundError(
            f"no motion_normal_*.pkl files in {folder.resolve()} (research-only data, not "
            "shipped with prediflow; see docs/data.md)"
        )
    rng = np.random.default_rng(seed)
    trials = []
    for kind, files in groups.items():
        files = files[:max_files] if max_files is not None else files
        for path, split in zip(
            files, _split_labels(len(files), split_fractions, rng), strict=True
        ):
            trials.append(_read_handover_file(path, fps, split, kind))
    log.info("read_handover: %d trials from %s", len(trials), folder)
    return trials


def _read_handover_file(path: Path, fps: float, split: str, kind: str) -> Trial:
    """Read one handover pickle; every problem raises ValueError naming ``path``."""
    try:
        data = load_pickle_restricted(path)
    except pickle.UnpicklingError as err:
        raise ValueError(f"{path}: {err}") from err
    except OSError as err:
        raise ValueError(f"{path}: cannot read ({_why(err)})") from err
    except Exception as err:  # EOFError, TypeError, ... from truncated or corrupt bytes
        raise ValueError(
            f"{path}: truncated or corrupt pickle (cannot be loaded: {_why(err)})"
        ) from err
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a dict of arrays, got {type(data).__name__}")
    arrays = {}
    for key in ("pose_receiver", "pose_giver"):
        if key not in data:
            raise ValueError(f"{path}: missing key {key!r} (has {sorted(str(k) for k in data)})")
        raw = data[key]
        if not isinstance(raw, np.ndarray):
            raise ValueError(f"{path}: {key} must be a NumPy array, got {type(raw).__name__}")
        if raw.dtype.kind not in "iuf":
            raise ValueError(f"{path}: {key} must be a real numeric array, got dtype {raw.dtype}")
        a = raw.astype(np.float64)
        if a.ndim != 3 or a.shape[1:] != (34, 3) or a.shape[0] < 2:
            raise ValueError(f"{path}: {key} must be (T >= 2, 34, 3), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{path}: {key} contains NaN/inf")
        if np.abs(a).max() > np.finfo(np.float32).max:
            raise ValueError(f"{path}: {key} has values beyond the float32 range")
        arrays[key] = a
    if arrays["pose_receiver"].shape != arrays["pose_giver"].shape:
        raise ValueError(
            f"{path}: pose_receiver {arrays['pose_receiver'].shape} and pose_giver "
            f"{arrays['pose_giver'].shape} differ in length"
        )
    try:
        human = resample(arrays["pose_receiver"], HANDOVER_FPS, fps)  # (T', 34, 3)
        partner = resample(arrays["pose_giver"][:, list(GIVER_UPPER_BODY)], HANDOVER_FPS, fps)
        return Trial(
            human=human,
            fps=float(fps),
            skeleton=BODY34,
            trial_id=path.stem,
            subject="unknown",
            split=split,
            robot=partner,  # (T', 24, 3)
            robot_name="partner_giver",
            keypoint_names=tuple(BODY34_JOINTS[j] for j in GIVER_UPPER_BODY),
            meta={
                "source": "dynamic_handover_h2h",
                "source_file": path.name,
                "source_fps": HANDOVER_FPS,
                "upsampled": bool(fps > HANDOVER_FPS),
                "kind": kind,
                "frame": "world",
            },
        )
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err


# --------------------------------------------------------------------------------------------
# BVH
# --------------------------------------------------------------------------------------------

# Y-up -> Z-up as the proper rotation R_x(+90 deg): (x, y, z)_yup -> (x, -z, y)_zup.
# det = +1, so handedness (and the left/right sides of the body) is preserved.
YUP_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_CHANNELS = {f"{a}{k}" for a in "xyz" for k in ("position", "rotation")}
CMU_131_SPLITS = {"131_01": "train", "131_02": "val", "131_03": "test"}


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file (native units and axes).

    Attributes:
        names: joint names in file order; End Sites are named ``<parent>_end``.
        parents: parent index per joint (-1 for the root); parents precede children.
        offsets: (J, 3) OFFSET of each joint in its parent's frame.
        channels: channel names per joint, in file order (End Sites have none).
        end_site: whether each joint is an End Site.
        motion: (F, C) channel values per frame, C = total number of channels.
        frame_time: seconds per frame.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_site: tuple[bool, ...]
    motion: np.ndarray
    frame_time: float

    @property
    def fps(self) -> float:
        """Frame rate; ``1 / frame_time`` snapped to an integer within 0.1 % (.0083333 -> 120)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps


def _float(tok: str, line: int, source: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise ValueError(f"{source}:{line}: malformed number {tok!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{source}:{line}: non-finite number {tok!r}")
    return v


def parse_bvh(text: str, source: str = "<bvh>") -> Bvh:
    """Parse the text of a BVH file (HIERARCHY + MOTION).

    Args:
        text: the file's content.
        source: name used in error messages (usually the path).

    Returns:
        The parsed :class:`Bvh`.

    Raises:
        ValueError: on a syntax error, a malformed number, or a frame / channel count mismatch,
            naming ``source`` and the line.
    """
    lines = text.splitlines()
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)
    if motion_at is None:
        raise ValueError(f"{source}: no MOTION section")
    # (token, line number) pairs of the hierarchy section
    toks = [(t, i + 1) for i, ln in enumerate(lines[:motion_at]) for t in ln.split()]
    if not toks or toks[0][0] != "HIERARCHY":
        raise ValueError(f"{source}: file must start with HIERARCHY")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_site: list[bool] = []
    stack: list[int] = []  # open joints
    pending: int | None = None  # joint declared, waiting for its "{"
    i = 1

    def need(n: int, what: str, line: int) -> None:
        if i + n >= len(toks):
            raise ValueError(f"{source}:{line}: truncated {what}")

    while i < len(toks):
        tok, line = toks[i]
        if tok in ("ROOT", "JOINT") or tok == "End":
            need(1, tok, line)
            if tok == "ROOT" and (stack or names):
                raise ValueError(f"{source}:{line}: only one ROOT is supported")
            if tok != "ROOT" and not stack:
                raise ValueError(f"{source}:{line}: {tok} outside ROOT")
            if tok == "End":
                if toks[i + 1][0] != "Site":
                    raise ValueError(f"{source}:{line}: expected 'End Site'")
                name = f"{names[stack[-1]]}_end"
            else:
                name = toks[i + 1][0]
                if name in names:
                    raise ValueError(f"{source}:{line}: duplicate joint name {name!r}")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            end_site.append(tok == "End")
            pending = len(names) - 1
            i += 2
        elif tok == "{":
            if pending is None:
                raise ValueError(f"{source}:{line}: '{{' without a joint")
            stack.append(pending)
            pending = None
            i += 1
        elif tok == "}":
            if not stack:
                raise ValueError(f"{source}:{line}: unbalanced '}}'")
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            need(3, "OFFSET", line)
            if not stack:
                raise ValueError(f"{source}:{line}: OFFSET outside a joint")
            offsets[stack[-1]] = [_float(t, ln, source) for t, ln in toks[i + 1 : i + 4]]
            i += 4
        elif tok == "CHANNELS":
            need(1, "CHANNELS", line)
            if not stack or end_site[stack[-1]]:
                raise ValueError(f"{source}:{line}: CHANNELS outside a joint")
            try:
                n = int(toks[i + 1][0])
            except ValueError:
                raise ValueError(f"{source}:{line}: malformed channel count") from None
            need(1 + n, "CHANNELS", line)
            chans = tuple(t for t, _ in toks[i + 2 : i + 2 + n])
            unknown = [c for c in chans if c.lower() not in _CHANNELS]
            if unknown:
                raise ValueError(f"{source}:{line}: unknown channels {unknown}")
            channels[stack[-1]] = chans
            i += 2 + n
        else:
            raise ValueError(f"{source}:{line}: unexpected token {tok!r} in HIERARCHY")
    if stack or pending is not None:
        raise ValueError(f"{source}: HIERARCHY has unclosed '{{'")
    if not names:
        raise ValueError(f"{source}: HIERARCHY declares no joints")

    # MOTION: "Frames: N", "Frame Time: dt", then N lines of C numbers.
    body = [(ln.strip(), k + 1) for k, ln in enumerate(lines) if k > motion_at and ln.strip()]
    if len(body) < 2:
        raise ValueError(f"{source}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    (frames_ln, l1), (ft_ln, l2) = body[0], body[1]
    m1 = re.fullmatch(r"Frames:\s*(\S+)", frames_ln)
    m2 = re.fullmatch(r"Frame Time:\s*(\S+)", ft_ln)
    if m1 is None or m2 is None:
        raise ValueError(f"{source}:{l1}: expected 'Frames: N' then 'Frame Time: dt'")
    try:
        n_frames = int(m1.group(1))
    except ValueError:
        raise ValueError(f"{source}:{l1}: malformed frame count {m1.group(1)!r}") from None
    frame_time = _float(m2.group(1), l2, source)
    if frame_time <= 0:
        raise ValueError(f"{source}:{l2}: Frame Time must be > 0, got {frame_time}")
    rows = body[2:]
    if len(rows) != n_frames:
        raise ValueError(f"{source}: declares {n_frames} frames but has {len(rows)} frame lines")
    n_ch = sum(len(c) for c in channels)
    motion = np.empty((n_frames, n_ch), dtype=np.float64)
    for f, (row, ln) in enumerate(rows):
        parts = row.split()
        if len(parts) != n_ch:
            raise ValueError(f"{source}:{ln}: {len(parts)} values, expected {n_ch} channels")
        try:
            motion[f] = np.array(parts, dtype=np.float64)
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise ValueError(f"{source}:{ln}: malformed number {bad!r}") from None
    if not np.isfinite(motion).all():
        f = int(np.argwhere(~np.isfinite(motion))[0, 0])
        raise ValueError(f"{source}:{rows[f][1]}: non-finite value in frame {f}")
    return Bvh(
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.asarray(offsets, dtype=np.float64),
        channels=tuple(channels),
        end_site=tuple(end_site),
        motion=motion,
        frame_time=frame_time,
    )


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _axis_rotation(axis: str, deg: np.ndarray) -> np.ndarray:
    """(F,) angles in degrees -> (F, 3, 3) right-handed rotations about ``axis``."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "x":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == "y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)  # (F, 3, 3)


def bvh_positions(bvh: Bvh) -> np.ndarray:
    """World positions of all joints by forward kinematics (native units and axes).

    A joint's local rotation is the product of its per-axis rotations in channel order
    (intrinsic; ``Zrotation Yrotation Xrotation`` gives ``Rz @ Ry @ Rx``), angles in degrees.
    Its local translation is ``OFFSET`` plus any position channels. Then
    ``p_j = p_parent + R_parent @ t_j`` and ``R_j = R_parent @ R_local``.

    Args:
        bvh: a parsed file.

    Returns:
        (F, J, 3) positions, J counting End Sites.
    """
    F, J = bvh.motion.shape[0], len(bvh.names)
    pos = np.zeros((F, J, 3))
    rot = np.zeros((F, J, 3, 3))
    col = 0
    for j in range(J):
        R = np.broadcast_to(np.eye(3), (F, 3, 3))
        t = np.broadcast_to(bvh.offsets[j], (F, 3)).copy()
        for name in bvh.channels[j]:
            axis, kind = name[0].lower(), name[1:].lower()
            v = bvh.motion[:, col]
            col += 1
            if kind == "rotation":
                R = R @ _axis_rotation(axis, v)
            else:
                t[:, "xyz".index(axis)] += v
        p = bvh.parents[j]
        if p < 0:
            pos[:, j], rot[:, j] = t, R
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", rot[:, p], t)
            rot[:, j] = rot[:, p] @ R
    return pos


def _relink(parents: Sequence[int], keep: Sequence[int]) -> tuple[int, ...]:
    """Parents within the kept joints ``keep`` (ascending): the nearest kept ancestor, or -1."""
    new_index = {j: n for n, j in enumerate(keep)}
    out = []
    for j in keep:
        p = parents[j]
        while p >= 0 and p not in new_index:
            p = parents[p]
        out.append(new_index.get(p, -1))
    return tuple(out)


def read_bvh(
    root: str | Path = "../shared/data/cmu_mocap_131_bvh",
    fps: float = 60.0,
    scale: float = 0.056444,
    split_map: dict[str, str] | None = None,
    drop_duplicate_joints: bool = True,
    joints: list[str] | None = None,
    include_end_sites: bool = False,
) -> list[Trial]:
    """Read every ``*.bvh`` file of a folder as one Trial each, by forward kinematics.

    Positions (see :func:`bvh_positions`) are multiplied by ``scale`` (CMU mocap units to
    metres by default), rotated from Y-up to Z-up by :data:`YUP_TO_ZUP` (``(x, y, z) ->
    (x, -z, y)``, a proper rotation) and linearly resampled from the file's rate to ``fps``
    (120 -> 60 Hz is exact decimation). There is no robot and no robot base: the frame is the
    mocap world frame. All files must share one hierarchy.

    Args:
        root: folder of ``.bvh`` files, or one ``.bvh`` file.
        fps: output frame rate in Hz.
        scale: metres per BVH unit.
        split_map: ``{file stem: split}``; default :data:`CMU_131_SPLITS`. Files it does not
            name go to ``train`` (with a warning).
        drop_duplicate_joints: drop joints with a zero OFFSET and no position channels (they
            sit on their parent) and re-link their children to the nearest kept ancestor.
            Ignored when ``joints`` is given.
        joints: optional explicit selection of joint names (kept in file order; parents are
            re-linked to the nearest selected ancestor).
        include_end_sites: also output End Sites (named ``<parent>_end``).

    Returns:
        One Trial per file (``trial_id`` = stem, ``subject`` = the stem's part before "_").

    Raises:
        FileNotFoundError: if the folder or its ``.bvh`` files are missing.
        ValueError: on a malformed file, unknown joint names, differing hierarchies, or bad
            arguments.
    """
    if not scale > 0:
        raise ValueError(f"scale must be > 0, got {scale}")
    root = Path(root)
    if root.is_file():
        files = [root]
    elif root.is_dir():
        files = sorted(root.glob("*.bvh"), key=_natural_key)
    else:
        raise FileNotFoundError(f"BVH folder or file not found: {root.resolve()}")
    if not files:
        raise FileNotFoundError(f"no .bvh files in {root.resolve()}")
    split_map = CMU_131_SPLITS if split_map is None else split_map
    bad = {k: v for k, v in split_map.items() if v not in SPLITS}
    if bad:
        raise ValueError(f"split_map values must be one of {SPLITS}, got {bad}")

    skeleton: Skeleton | None = None
    trials = []
    for path in files:
        bvh = parse_bvh(path.read_text(), source=str(path))
        available = [
            n for n, e in zip(bvh.names, bvh.end_site, strict=True) if include_end_sites or not e
        ]
        if joints is not None:
            unknown = [n for n in joints if n not in available]
            if unknown:
                raise ValueError(f"unknown joints: {unknown}; available: {available}")
            keep = [j for j, n in enumerate(bvh.names) if n in set(joints)]
        else:
            keep = [j for j, n in enumerate(bvh.names) if n in available]
            if drop_duplicate_joints:
                keep = [
                    j for j in keep
                    if bvh.parents[j] < 0
                    or np.abs(bvh.offsets[j]).max() > 1e-9
                    or any(c[1:].lower() == "position" for c in bvh.channels[j])
                ]  # fmt: skip
        skel = Skeleton("bvh", tuple(bvh.names[j] for j in keep), _relink(bvh.parents, keep))
        if skeleton is not None and skel != skeleton:
            raise ValueError(f"{path}: hierarchy differs from {files[0]}; read them separately")
        skeleton = skel
        if bvh.motion.shape[0] < 2:
            raise ValueError(f"{path}: needs at least 2 frames, has {bvh.motion.shape[0]}")
        pos = bvh_positions(bvh)[:, keep] * scale  # (F, J, 3) metres, Y-up
        pos = pos @ YUP_TO_ZUP.T  # (F, J, 3) Z-up
        stem = path.stem
        if stem not in split_map:
            log.warning("read_bvh: %s not in split_map, using 'train'", stem)
        trials.append(
            Trial(
                human=resample(pos, bvh.fps, fps),
                fps=float(fps),
                skeleton=skel,
                trial_id=stem,
                subject=stem.split("_")[0],
                split=split_map.get(stem, "train"),
                meta={
                    "source_file": path.name,
                    "source_fps": bvh.fps,
                    "upsampled": bool(fps > bvh.fps),
                    "scale": scale,
                    "frame": "world",
                },
            )
        )
    return trials


# --------------------------------------------------------------------------------------------
# KTH handover sample (OptiTrack CSV)
# --------------------------------------------------------------------------------------------

KTH_SEGMENTS: tuple[str, ...] = (
    "hip", "ab", "chest", "neck", "head", "LShoulder", "LUArm", "LFArm", "LHand",
    "RShoulder", "RUArm", "RFArm", "RHand",
)  # fmt: skip
KTH_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11)
KTH_FPS = 120.0


def _read_xyz_csv(path: Path) -> np.ndarray:
    if not path.is_file():
        raise FileNotFoundError(f"KTH handover file missing: {path}")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ValueError(f"{path}: cannot read as CSV ({_why(err)})") from err
    if not rows or rows[0][:3] != ["x", "y", "z"]:
        raise ValueError(f"{path}: expected a header starting with x,y,z")
    values = []
    for n, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) < 3:
            raise ValueError(f"{path}: row {n} has {len(row)} columns, expected x,y,z first")
        try:
            values.append([float(v) for v in row[:3]])
        except ValueError as err:
            raise ValueError(f"{path}: row {n}: malformed number ({err})") from None
    xyz = np.array(values, dtype=np.float64).reshape(-1, 3)
    if xyz.shape[0] < 2 or not np.isfinite(xyz).all():
        raise ValueError(f"{path}: needs >= 2 finite rows of x,y,z")
    if np.abs(xyz).max() > np.finfo(np.float32).max:
        raise ValueError(f"{path}: values beyond the float32 range")
    return xyz  # (T, 3)


def read_kth(
    root: str | Path = "../shared/data/kth_h2h_handover_sample",
    fps: float = 60.0,
    split: str = "test",
) -> list[Trial]:
    """Read the single public KTH human-human handover sample (Khanna et al., RO-MAN 2023; MIT).

    ``human`` is the taker's 13 upper-body OptiTrack segment origins, ``robot`` the giver's
    (``robot_name`` "partner_giver"), world frame z up, metres, resampled 120 -> ``fps`` Hz.

    Args:
        root: the sample folder (containing ``handover_sample/``) or ``handover_sample`` itself.
        fps: output frame rate in Hz.
        split: split of the one trial.

    Returns:
        A list with one Trial.

    Raises:
        FileNotFoundError: if the folder or a segment file is missing.
        ValueError: on malformed CSV or mismatched lengths.
    """
    root = Path(root)
    folder = root / "handover_sample" if (root / "handover_sample").is_dir() else root
    if not folder.is_dir():
        raise FileNotFoundError(f"KTH handover sample not found at {root.resolve()}")
    streams = {}
    for who in ("taker", "giver"):
        segs = [_read_xyz_csv(folder / f"{who}_{s}_pose_saved.csv") for s in KTH_SEGMENTS]
        if len({s.shape[0] for s in segs}) != 1:
            raise ValueError(f"{folder}: {who} segment files differ in length")
        streams[who] = np.stack(segs, axis=1)  # (T, 13, 3)
    if streams["taker"].shape != streams["giver"].shape:
        raise ValueError(f"{folder}: taker and giver recordings differ in length")
    return [
        Trial(
            human=resample(streams["taker"], KTH_FPS, fps),
            fps=float(fps),
            skeleton=Skeleton("kth_optitrack13", KTH_SEGMENTS, KTH_PARENTS),
            trial_id="kth_handover_sample",
            subject="unknown",
            split=split,
            robot=resample(streams["giver"], KTH_FPS, fps),
            robot_name="partner_giver",
            keypoint_names=KTH_SEGMENTS,
            meta={"source_fps": KTH_FPS, "upsampled": bool(fps > KTH_FPS), "frame": "world"},
        )
    ]
