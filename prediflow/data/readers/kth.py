"""Reader of the single public KTH handover sample (OptiTrack CSV, 120 Hz; MIT licence).

A data config names it as ``source: {_target_: prediflow.data.readers.kth.read_kth}``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from prediflow.data.readers.common import why
from prediflow.data.trial import Skeleton, Trial
from prediflow.ops.resample import resample

# Data version of this reader (prediflow.data.catalog.source_version): bump it when the reader's
# output changes for the same config; dataset caches and the data signature of model files follow.
# Comment, docstring or refactoring edits need no bump.
SOURCE_VERSION = 1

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
        raise ValueError(f"{path}: cannot read as CSV ({why(err)})") from err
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
