"""Reader of the prediflow Trial format: a directory of ``manifest.json`` + one ``.npz`` each.

``conf/data/npz.yaml`` names it as ``source: {_target_: prediflow.data.readers.npz.read_npz}``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path, PurePosixPath, PureWindowsPath

import numpy as np

from prediflow.data.readers.common import why
from prediflow.data.trial import FORMAT, SPLITS, Skeleton, Trial, trial_from_entry

# Data version of this reader (prediflow.data.catalog.source_version): bump it when the reader's
# output changes for the same config; dataset caches and the data signature of model files follow.
# Comment, docstring or refactoring edits need no bump.
SOURCE_VERSION = 1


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
        raise ValueError(f"{mpath}: cannot read the manifest ({why(err)})") from err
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
        raise ValueError(f"{where} cannot be resolved ({why(err)})") from err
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
        f"{fpath}: truncated or corrupt .npz ({what} cannot be read: {why(problem)})"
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
