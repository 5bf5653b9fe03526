"""Reader of Biovision BVH mocap (e.g. CMU subject 131), by forward kinematics.

``conf/data/bvh.yaml`` names it as ``source: {_target_: prediflow.data.readers.bvh.read_bvh}``.
The file format itself is :mod:`prediflow.data.readers.bvh_format`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from prediflow.data.readers.bvh_format import bvh_positions, parse_bvh
from prediflow.data.readers.common import natural_key
from prediflow.data.trial import SPLITS, Skeleton, Trial
from prediflow.ops.resample import resample

log = logging.getLogger(__name__)

# Data version of this reader (prediflow.data.catalog.source_version): bump it when the reader's
# output changes for the same config; dataset caches and the data signature of model files follow.
# Comment, docstring or refactoring edits need no bump.
SOURCE_VERSION = 1

# Y-up -> Z-up as the proper rotation R_x(+90 deg): (x, y, z)_yup -> (x, -z, y)_zup.
# det = +1, so handedness (and the left/right sides of the body) is preserved.
YUP_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
CMU_131_SPLITS = {"131_01": "train", "131_02": "val", "131_03": "test"}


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
        files = sorted(root.glob("*.bvh"), key=natural_key)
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
