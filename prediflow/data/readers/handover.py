"""Reader of the human-human handover pickles (ZED BODY_34, 30 Hz; Kim et al., ICRA 2025).

The receiver is the predicted human; the giver's upper body fills the ``robot`` slot.
``conf/data/handover.yaml`` names it as
``source: {_target_: prediflow.data.readers.handover.read_handover}``. The pickles are loaded
with :class:`RestrictedUnpickler`, which resolves only the globals NumPy arrays need.
With ``phases=true`` each Trial carries per-frame handover phases as ``events``
(:mod:`prediflow.data.readers.handover_phases`).
"""

from __future__ import annotations

import logging
import math
import pickle
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from prediflow.data.readers.common import natural_key, split_labels, why
from prediflow.data.readers.handover_phases import PHASE_NAMES, phase_labels, transfer_frame
from prediflow.data.trial import Skeleton, Trial
from prediflow.ops.resample import resample

log = logging.getLogger(__name__)

# Data version of this reader (prediflow.data.catalog.source_version): bump it when the reader's
# output changes for the same config; dataset caches and the data signature of model files follow.
# Comment, docstring or refactoring edits need no bump.
SOURCE_VERSION = 1
# Options added after version 1, each with the value that reproduces version 1's output: at that
# value an option is left out of the cache key (prediflow.data.catalog.source_key), so the caches
# and data signatures of configs written before the option existed keep matching.
SOURCE_NEUTRAL_OPTIONS = {
    "read_handover": {"variation_split": "mixed", "phases": False, "phase_window_seconds": 0.5}
}
VARIATION_SPLITS = ("mixed", "ood")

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


def read_handover(
    root: str | Path = "../shared/data/dynamic_handover_h2h",
    fps: float = 60.0,
    split_fractions: Sequence[float] = (0.7, 0.15, 0.15),
    seed: int = 0,
    include_variation: bool = False,
    max_files: int | None = None,
    variation_split: str = "mixed",
    phases: bool = False,
    phase_window_seconds: float = 0.5,
) -> list[Trial]:
    """Read the dynamic human-human handover set (Kim et al., ICRA 2025; research-only).

    Each pickle is one Trial (``trial_id`` = file stem, ``subject`` = "unknown"): ``human`` is
    the receiver's 34 BODY_34 joints, and ``robot`` holds the giver's 24 upper-body keypoints
    (joints 0-17 and 26-31, ``robot_name`` "partner_giver"), because no robot was recorded.
    Positions stay in the recording's world frame (z up, metres; the giver stands near the
    origin): there is no robot base to re-express them in. The 30 Hz streams are linearly
    resampled to ``fps`` (``meta["upsampled"]`` says whether frames were invented).

    Files are split per file by a permutation seeded with ``seed``. The in-distribution
    ("normal") files are split by ``split_fractions``; the out-of-distribution ("variation")
    files, if included, are split the same way on their own (``variation_split="mixed"``, so
    every split gets its share of both) or all go to the ``ood`` split
    (``variation_split="ood"``: evaluated, never trained on). Either way the normal files get
    the same splits as without the variation files.

    With ``phases`` each Trial's ``events`` label every frame ``approach``, ``transfer`` or
    ``retreat`` (``event_names`` :data:`~prediflow.data.readers.handover_phases.PHASE_NAMES`):
    ``transfer`` is the frames within ``phase_window_seconds`` of the moment the object changes
    hands (:func:`~prediflow.data.readers.handover_phases.transfer_frame`, from ``pose_object``
    or, without a usable one, the closest hands); ``meta`` records that moment
    (``transfer_frame`` at 30 Hz, ``transfer_s``) and ``phase_reference`` (``object`` or
    ``hands``).

    Args:
        root: dataset folder (with ``whole_motions/``) or the folder holding the ``.pkl`` files;
            a relative path is resolved against the working directory.
        fps: output frame rate in Hz.
        split_fractions: train, val, test fractions (non-negative, summing to 1).
        seed: seed of the split permutation.
        include_variation: also read the ``motion_variation_*`` files.
        max_files: read only the first ``max_files`` files of each kind (natural order), e.g.
            for tests.
        variation_split: ``mixed`` (default) or ``ood``: where the variation files go.
        phases: attach the handover phases as ``events``.
        phase_window_seconds: half-width W of the ``transfer`` phase in seconds (>= 0).

    Returns:
        One Trial per file, in natural file order.

    Raises:
        FileNotFoundError: if the folder or its pickles are missing (the data is not shipped).
        ValueError: naming the file, if it cannot be read, is truncated or corrupt, is refused
            (a global other than NumPy's), lacks a key, or has a non-numeric dtype, a wrong
            shape, NaN/inf or values beyond float32; or on bad arguments (``fps``, fractions,
            ``variation_split``, ``phase_window_seconds``).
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
    if variation_split not in VARIATION_SPLITS:
        raise ValueError(
            f"variation_split must be one of {VARIATION_SPLITS}, got {variation_split!r}"
        )
    if variation_split == "ood" and not include_variation:
        raise ValueError(
            "variation_split='ood' puts the motion_variation_* files in the ood split, but "
            "include_variation=false does not read them: set include_variation=true"
        )
    window = _phase_window(phase_window_seconds) if phases else None
    root = Path(root)
    folder = root / "whole_motions" if (root / "whole_motions").is_dir() else root
    if not folder.is_dir():
        raise FileNotFoundError(
            f"handover data not found at {root.resolve()}: the dynamic handover dataset is "
            "research-only and is not shipped with prediflow; see docs/data.md for how to get it"
        )
    kinds = ["normal"] + (["variation"] if include_variation else [])
    groups = {k: sorted(folder.glob(f"motion_{k}_*.pkl"), key=natural_key) for k in kinds}
    if not groups["normal"]:
        raise FileNotFoundError(
            f"no motion_normal_*.pkl files in {folder.resolve()} (research-only data, not "
            "shipped with prediflow; see docs/data.md)"
        )
    rng = np.random.default_rng(seed)
    trials = []
    for kind, files in groups.items():
        files = files[:max_files] if max_files is not None else files
        if kind == "variation" and variation_split == "ood":
            splits = ["ood"] * len(files)
        else:
            splits = split_labels(len(files), split_fractions, rng)
        for path, split in zip(files, splits, strict=True):
            trials.append(_read_handover_file(path, fps, split, kind, window))
    log.info("read_handover: %d trials from %s", len(trials), folder)
    return trials


def _phase_window(seconds: object) -> float:
    """``phase_window_seconds`` as a float, or ValueError."""
    if (
        isinstance(seconds, bool)
        or not isinstance(seconds, int | float)
        or not math.isfinite(seconds)
        or seconds < 0
    ):
        raise ValueError(f"phase_window_seconds must be a finite number >= 0, got {seconds!r}")
    return float(seconds)


def _object_track(data: dict, n_frames: int) -> np.ndarray | None:
    """``pose_object`` as (T, 3) float64, or None when it is absent or not a real array."""
    raw = data.get("pose_object")
    if not isinstance(raw, np.ndarray) or raw.dtype.kind not in "iuf":
        return None
    obj = raw.astype(np.float64)
    return obj if obj.shape == (n_frames, 3) else None


def _read_handover_file(
    path: Path, fps: float, split: str, kind: str, phase_window: float | None = None
) -> Trial:
    """Read one handover pickle; every problem raises ValueError naming ``path``.

    ``phase_window`` (seconds): attach the handover phases as ``events``; ``None``: none.
    """
    try:
        data = load_pickle_restricted(path)
    except pickle.UnpicklingError as err:
        raise ValueError(f"{path}: {err}") from err
    except OSError as err:
        raise ValueError(f"{path}: cannot read ({why(err)})") from err
    except Exception as err:  # EOFError, TypeError, ... from truncated or corrupt bytes
        raise ValueError(
            f"{path}: truncated or corrupt pickle (cannot be loaded: {why(err)})"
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
    meta = {
        "source": "dynamic_handover_h2h",
        "source_file": path.name,
        "source_fps": HANDOVER_FPS,
        "upsampled": bool(fps > HANDOVER_FPS),
        "kind": kind,
        "frame": "world",
    }
    try:
        human = resample(arrays["pose_receiver"], HANDOVER_FPS, fps)  # (T', 34, 3)
        partner = resample(arrays["pose_giver"][:, list(GIVER_UPPER_BODY)], HANDOVER_FPS, fps)
        events = None
        if phase_window is not None:
            receiver, giver = arrays["pose_receiver"], arrays["pose_giver"]
            obj = _object_track(data, receiver.shape[0])
            frame, reference = transfer_frame(receiver, giver, obj)
            transfer_s = frame / HANDOVER_FPS
            events = phase_labels(human.shape[0], fps, transfer_s, phase_window)  # (T',)
            meta.update(transfer_frame=frame, transfer_s=transfer_s, phase_reference=reference)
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
            events=events,
            event_names=None if events is None else PHASE_NAMES,
            meta=meta,
        )
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err
