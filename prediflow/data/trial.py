"""The Trial: one continuous recording, and its on-disk format (one ``.npz`` per trial + manifest).

Format (documented for users in ``docs/data.md``)::

    <root>/manifest.json     {"format": "prediflow-trials/1", "fps": 60.0,
                              "skeleton": {"name": ..., "joint_names": [...], "parents": [...]},
                              "robot": {"name": ..., "keypoint_names": [...]} | null,
                              "event_names": [...] | null,
                              "trials": [{"trial_id": ..., "subject": ..., "split": ...,
                                          "file": "<trial_id>.npz"}, ...]}
    <root>/<trial_id>.npz    human (T, J, 3) float32 metres, robot-base frame, z up
                             [robot_q (T, Q)] [robot (T, K, 3)] [events (T,) int64]

All arrays of one trial share T. Every trial of a directory shares fps, skeleton and robot.
:func:`trials_digest` hashes the content of trials (arrays and descriptions, not the files), so
the same data give the same digest on any machine, from a cache or freshly generated.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from prediflow.data.cachefs import atomic_file, atomic_write_text

FORMAT = "prediflow-trials/1"
#: ``ood``: out-of-distribution trials, evaluated (``eval.splits``), never trained on.
SPLITS = ("train", "val", "test", "ood")

#: What to do when a split that is asked for has no trials (how to get some).
SPLIT_HINTS = {
    "ood": (
        "the ood split holds the trials a reader marks out-of-distribution, e.g. data=handover "
        "with data.source.include_variation=true data.source.variation_split=ood"
    ),
}


def missing_split_message(name: str, split: str, what: str = "trials") -> str:
    """The error text for a split of dataset ``name`` without ``what`` (with its hint)."""
    hint = SPLIT_HINTS.get(split)
    return f"dataset {name!r} has no {split!r} {what}" + (f" ({hint})" if hint else "")


@dataclass(frozen=True)
class Skeleton:
    """Joint names and parent indices (-1 for the root) of a human skeleton."""

    name: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.joint_names) != len(self.parents):
            raise ValueError(
                f"skeleton {self.name!r}: {len(self.joint_names)} joint names but "
                f"{len(self.parents)} parents"
            )
        for j, p in enumerate(self.parents):
            if not -1 <= p < j:
                raise ValueError(
                    f"skeleton {self.name!r}: parent of joint {j} ({self.joint_names[j]}) is {p};"
                    " parents must precede their children (-1 for the root)"
                )

    @property
    def n_joints(self) -> int:
        """J, the number of joints."""
        return len(self.joint_names)

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "name": self.name,
            "joint_names": list(self.joint_names),
            "parents": list(self.parents),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        """Inverse of :meth:`to_dict`."""
        return cls(d["name"], tuple(d["joint_names"]), tuple(int(p) for p in d["parents"]))


@dataclass
class Trial:
    """One continuous recording of a human (and optionally a robot or partner).

    Attributes:
        human: (T, J, 3) float32 joint positions in metres, robot-base frame, z up.
        fps: frame rate in Hz.
        skeleton: joint names and parents of ``human``.
        trial_id: unique id within its dataset.
        subject: who was recorded (used to spread people over splits).
        split: one of :data:`SPLITS` (``train``, ``val``, ``test``, ``ood``).
        robot_q: optional (T, Q) robot joint angles in radians.
        robot: optional (T, K, 3) robot keypoints (forward kinematics of ``robot_q``) or partner
            keypoints, same frame as ``human``.
        robot_name: name of the robot (or partner stream).
        keypoint_names: K names of the ``robot`` keypoints.
        events: optional (T,) int64 per-frame event labels indexing ``event_names``.
        event_names: the label vocabulary of ``events``.
    """

    human: np.ndarray
    fps: float
    skeleton: Skeleton
    trial_id: str
    subject: str = ""
    split: str = "train"
    robot_q: np.ndarray | None = None
    robot: np.ndarray | None = None
    robot_name: str | None = None
    keypoint_names: tuple[str, ...] | None = None
    events: np.ndarray | None = None
    event_names: tuple[str, ...] | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.human = np.asarray(self.human, dtype=np.float32)
        if self.robot is not None:
            self.robot = np.asarray(self.robot, dtype=np.float32)
        if self.robot_q is not None:
            self.robot_q = np.asarray(self.robot_q, dtype=np.float32)
        if self.events is not None:
            self.events = np.asarray(self.events, dtype=np.int64)
        self.validate()

    @property
    def n_frames(self) -> int:
        """T, the number of frames."""
        return int(self.human.shape[0])

    @property
    def has_robot(self) -> bool:
        """Whether a robot (or partner) keypoint stream is present."""
        return self.robot is not None

    def validate(self) -> None:
        """Check shapes, finiteness and consistency; raise ``ValueError`` naming the problem."""
        tid = self.trial_id
        h = self.human
        if h.ndim != 3 or h.shape[-1] != 3:
            raise ValueError(f"trial {tid}: human must be (T, J, 3), got {h.shape}")
        if h.shape[1] != self.skeleton.n_joints:
            raise ValueError(
                f"trial {tid}: human has {h.shape[1]} joints but skeleton "
                f"{self.skeleton.name!r} names {self.skeleton.n_joints}"
            )
        if not np.isfinite(h).all():
            bad = np.argwhere(~np.isfinite(h))[0]
            raise ValueError(
                f"trial {tid}: human has NaN/inf (first at frame {bad[0]}, joint {bad[1]})"
            )
        if not self.fps > 0:
            raise ValueError(f"trial {tid}: fps must be > 0, got {self.fps}")
        if self.split not in SPLITS:
            raise ValueError(f"trial {tid}: split must be one of {SPLITS}, got {self.split!r}")
        T = h.shape[0]
        if self.robot is not None:
            r = self.robot
            if r.ndim != 3 or r.shape[0] != T or r.shape[-1] != 3:
                raise ValueError(f"trial {tid}: robot must be (T={T}, K, 3), got {r.shape}")
            if not np.isfinite(r).all():
                raise ValueError(f"trial {tid}: robot keypoints contain NaN/inf")
            if self.keypoint_names is not None and len(self.keypoint_names) != r.shape[1]:
                raise ValueError(
                    f"trial {tid}: {r.shape[1]} robot keypoints but "
                    f"{len(self.keypoint_names)} keypoint names"
                )
        if self.robot_q is not None:
            q = self.robot_q
            if q.ndim != 2 or q.shape[0] != T:
                raise ValueError(f"trial {tid}: robot_q must be (T={T}, Q), got {q.shape}")
            if not np.isfinite(q).all():
                raise ValueError(f"trial {tid}: robot_q contains NaN/inf")
        if self.events is not None:
            e = self.events
            if e.shape != (T,):
                raise ValueError(f"trial {tid}: events must be (T={T},), got {e.shape}")
            if self.event_names is None:
                raise ValueError(f"trial {tid}: events given without event_names")
            if e.min() < 0 or e.max() >= len(self.event_names):
                raise ValueError(f"trial {tid}: event label outside [0, {len(self.event_names)})")


def save_trial_dir(trials: list[Trial], root: str | Path) -> Path:
    """Write trials as one ``.npz`` per trial plus ``manifest.json`` (the format above).

    Args:
        trials: trials sharing fps, skeleton and robot description.
        root: destination directory (created).

    Returns:
        The directory path.
    """
    if not trials:
        raise ValueError("save_trial_dir: no trials given")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    first = trials[0]
    for t in trials[1:]:
        if t.fps != first.fps or t.skeleton != first.skeleton:
            raise ValueError(
                f"trial {t.trial_id}: fps/skeleton differ from trial {first.trial_id}"
            )
    entries = []
    for t in trials:
        arrays = {"human": t.human}
        for key in ("robot_q", "robot", "events"):
            if getattr(t, key) is not None:
                arrays[key] = getattr(t, key)
        fname = f"{t.trial_id}.npz"
        with atomic_file(root / fname) as f:  # an interrupted write never leaves a half file
            np.savez_compressed(f, **arrays)
        entries.append(
            {
                "trial_id": t.trial_id,
                "subject": t.subject,
                "split": t.split,
                "file": fname,
                "meta": t.meta,
            }
        )
    manifest = {
        "format": FORMAT,
        "fps": float(first.fps),
        "skeleton": first.skeleton.to_dict(),
        "robot": None
        if first.robot is None
        else {"name": first.robot_name, "keypoint_names": list(first.keypoint_names or [])},
        "event_names": None if first.event_names is None else list(first.event_names),
        "trials": entries,
    }
    atomic_write_text(root / "manifest.json", json.dumps(manifest, indent=1))
    return root


def load_trial_dir(root: str | Path) -> list[Trial]:
    """Read a directory written by :func:`save_trial_dir` (or by hand, following the format).

    Raises:
        FileNotFoundError: if the manifest or a listed trial file is missing.
        ValueError: if the manifest is malformed, a trial file is unreadable (truncated, not an
            ``.npz``) or an array is invalid (NaN, wrong shape).
    """
    root = Path(root)
    mpath = root / "manifest.json"
    if not mpath.is_file():
        raise FileNotFoundError(f"no manifest.json in {root} (see docs/data.md for the format)")
    try:
        manifest = json.loads(mpath.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{mpath}: not valid JSON ({err})") from err
    for key in ("fps", "skeleton", "trials"):
        if key not in manifest:
            raise ValueError(f"{mpath}: missing key {key!r}")
    skeleton = Skeleton.from_dict(manifest["skeleton"])
    trials = []
    for entry in manifest["trials"]:
        fpath = root / entry["file"]
        if not fpath.is_file():
            raise FileNotFoundError(f"trial file {fpath} listed in {mpath} does not exist")
        arrays = _read_npz(fpath)
        if "human" not in arrays:
            raise ValueError(f"{fpath}: no 'human' array")
        trials.append(trial_from_entry(arrays, manifest, entry, skeleton))
    return trials


def trial_from_entry(
    arrays: dict[str, np.ndarray],
    manifest: dict[str, Any],
    entry: dict[str, Any],
    skeleton: Skeleton | dict[str, Any],
) -> Trial:
    """One :class:`Trial` from a trial file's arrays and its manifest entry (the npz format).

    Args:
        arrays: ``human`` (T, J, 3) and optionally ``robot``, ``robot_q``, ``events``.
        manifest: the folder's manifest (``fps``, ``robot``, ``event_names``).
        entry: the trial's manifest entry (``trial_id``, ``subject``, ``split``, ``meta``).
        skeleton: the manifest's skeleton (parsed or as stored).
    """
    robot = manifest.get("robot")
    events = manifest.get("event_names")
    return Trial(
        human=arrays["human"],
        fps=float(manifest["fps"]),
        skeleton=skeleton,
        trial_id=str(entry["trial_id"]),
        subject=str(entry.get("subject", "")),
        split=str(entry.get("split", "train")),
        robot_q=arrays.get("robot_q"),
        robot=arrays.get("robot"),
        robot_name=None if robot is None else robot.get("name"),
        keypoint_names=None if robot is None else tuple(robot.get("keypoint_names", [])) or None,
        events=arrays.get("events"),
        event_names=None if events is None else tuple(events),
        meta=dict(entry.get("meta", {})),
    )


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` file; ``ValueError`` naming the file if it is unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        raise ValueError(f"{path}: unreadable trial file, truncated or corrupt? ({err})") from err


def _update_array(digest: Any, name: str, a: np.ndarray | None) -> None:
    """Feed one array (name, dtype, shape and bytes; or its absence) into ``digest``."""
    if a is None:
        digest.update(f"{name}:none;".encode())
        return
    a = np.ascontiguousarray(a)
    digest.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
    digest.update(a.data)


def trials_digest(trials: list[Trial]) -> str:
    """Hex sha256 of the content of ``trials`` (in order): every array and description.

    Independent of files and their compression, so a dataset read from a cache and the same one
    generated afresh, on any machine, have one digest; any changed value changes it.
    """
    digest = hashlib.sha256()
    for t in trials:
        desc = {
            "trial_id": t.trial_id,
            "subject": t.subject,
            "split": t.split,
            "fps": float(t.fps),
            "skeleton": t.skeleton.to_dict(),
            "robot_name": t.robot_name,
            "keypoint_names": None if t.keypoint_names is None else list(t.keypoint_names),
            "event_names": None if t.event_names is None else list(t.event_names),
            "meta": t.meta,
        }
        digest.update(json.dumps(desc, sort_keys=True, default=str).encode())
        for name in ("human", "robot_q", "robot", "events"):
            _update_array(digest, name, getattr(t, name))
    return digest.hexdigest()
