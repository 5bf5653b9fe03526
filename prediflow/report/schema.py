"""The ``metrics.json`` file format: one definition shared by its writer and its readers.

Every finished ``train.py``, ``pretrain.py`` and ``evaluate.py`` job writes one ``metrics.json``
in its run directory with :func:`write_metrics`; the report, the learning curves and the tests
read it back with :func:`read_metrics`. The file is one JSON object whose top-level keys are
listed, with their meaning, in :data:`TOP_LEVEL_KEYS`, plus ``schema_version``
(:data:`SCHEMA_VERSION`). Non-finite floats are written as ``null`` (strict JSON for other
tools), keys sorted, indent 1.

Versions. A file without ``schema_version`` was written before the key existed and is version 1,
the layout described here. Adding a key is not a new version (readers ignore keys they do not
know); renaming, removing or changing the meaning of a key is, and :func:`read_metrics` refuses
a version newer than :data:`SCHEMA_VERSION` instead of misreading it.

Why here. The writer lives in ``prediflow.tasks`` (orchestration), the readers in
``prediflow.report``; ``tasks`` already imports ``report`` (the results table, the W&B tables),
never the reverse, so this module sits in ``report`` and imports the standard library only.
``prediflow.metrics`` would be the other candidate, but it is the pure metric math (no I/O).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

#: The file name in every run directory.
METRICS_FILE = "metrics.json"
#: The key :func:`write_metrics` adds; metadata of the file format, not a result.
VERSION_KEY = "schema_version"
#: The version this code writes and the newest it reads.
SCHEMA_VERSION = 1
#: The version of a file that has no :data:`VERSION_KEY` (written before it existed).
LEGACY_VERSION = 1

#: Top-level keys of version 1 and what they hold. ``<metric>`` keys follow
#: :mod:`prediflow.metrics` (``ade_best``, ``fde_0.5s_median``, ``group/<event>/ade_median``,
#: ``mpjpe_worst``, ``energy_score``, ``coverage``, ``rank_hist_<j>``, ``apd``, ...).
TOP_LEVEL_KEYS: dict[str, str] = {
    "config": (
        "what was run (every job): refiner ('none' for a predictor alone), robot_cond, agg, "
        "predictor, predictor_latent, teacher_latent, train_mode, prediction, seed, n, m, "
        "n_steps, param, grid_frac, data, device; pretrain.py adds ddim_steps; evaluate.py "
        "adds ckpt (the model file read)"
    ),
    # One block per evaluated split (eval.splits / evaluate.py splits=, default val and test).
    "val": "validation-split metrics, <metric> -> float or null",
    "test": "test-split metrics, <metric> -> float or null",
    "ood": (
        "out-of-distribution split (eval.splits with ood, e.g. experiment=handover_cpu), "
        "<metric> -> float or null"
    ),
    "all": "evaluate.py splits=[all]: every window of every trial, <metric> -> float or null",
    "baselines": (
        "test-split metrics of the predictor-only baselines: predictor, sample_mean, shrink "
        "(with shrink_factor), last_frame, knn (with k, stride) and knn_mean (with k), each "
        "<metric> -> float with its validation numbers nested under 'val'"
    ),
    "timing": (
        "inference latency of one observation: predictor_s, refiner_s (with a refiner), "
        "total_s, total_std_s (seconds), n, m, device (a description of the processor)"
    ),
    "wall_s": "the job's wall time in seconds (setup, training and evaluation)",
    "alpha": "train.py with a residual refiner: the refiner's residual scale α (float)",
    "convergence": (
        "train.py with a refiner, pretrain.py mode=train: the plateau verdict of the run's "
        "validation curve (prediflow.metrics.convergence.plateau_verdict: metric, plateau, "
        "rel_change, window_steps, last_step, best, best_step, plateau_step, n_points, "
        "n_nonfinite, window_frac, tol, reason)"
    ),
    "convergence_stages": (
        "train.py: the verdict of each predictor stage this run's cache trained (teacher, "
        "predictor, ...), stage -> the convergence block plus 'dir'"
    ),
    "data": (
        "evaluate.py: what was evaluated against what the model was trained on: name, "
        "signature, root, trained_on, same_as_training, note, trials, windows"
    ),
    "fast_dev_run": "true for a Lightning fast_dev_run smoke run (then only config is written)",
}


class MetricsFileError(ValueError):
    """A ``metrics.json`` that cannot be read, is not in a known format, or lacks a section."""


def _finite_or_null(x: Any) -> Any:
    """``x`` with every non-finite float (NaN, ±inf) turned into None, recursively."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite_or_null(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite_or_null(v) for v in x]
    return x


def write_metrics(path: str | Path, data: dict[str, Any]) -> Path:
    """Write a run's ``metrics.json`` atomically, stamped with :data:`SCHEMA_VERSION`.

    The file is written beside ``path`` and renamed over it, so a reader sees the old file or
    the whole new one, never half of it. ``data`` itself is not modified.

    Args:
        path: the file to write (its folder is made).
        data: the results, keyed by :data:`TOP_LEVEL_KEYS`.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        TypeError: if ``data`` is not a dict.
        ValueError: if ``data`` already holds ``schema_version`` (the writer owns that key).
    """
    if not isinstance(data, dict):
        raise TypeError(f"{path}: metrics must be a dict, got {type(data).__name__}")
    if VERSION_KEY in data:
        raise ValueError(f"{path}: {VERSION_KEY!r} is set by write_metrics, not by the caller")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = _finite_or_null({**data, VERSION_KEY: SCHEMA_VERSION})
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(body, indent=1, sort_keys=True))
    tmp.replace(path)
    return path


def file_version(data: dict[str, Any], path: str | Path = METRICS_FILE) -> int:
    """The format version of a parsed ``metrics.json`` (:data:`LEGACY_VERSION` without one).

    Raises:
        MetricsFileError: if the version is not a positive integer or is newer than this
            code reads; the message names the file.
    """
    version = data.get(VERSION_KEY, LEGACY_VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise MetricsFileError(
            f"{path}: {VERSION_KEY} must be a positive integer, got {version!r}"
        )
    if version > SCHEMA_VERSION:
        raise MetricsFileError(
            f"{path}: {VERSION_KEY} {version} is newer than this prediflow reads "
            f"(up to {SCHEMA_VERSION}); update prediflow to read it"
        )
    return version


def read_metrics(path: str | Path) -> dict[str, Any]:
    """Read a run's ``metrics.json``: the results as :func:`write_metrics` was given them.

    Args:
        path: the ``metrics.json`` file.

    Returns:
        The top-level object without ``schema_version`` (a version-1 file without the key
        reads the same).

    Raises:
        MetricsFileError: if the file cannot be read, is not JSON, is not a JSON object, or
            has an unknown or newer ``schema_version``; the message names the file.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MetricsFileError(f"cannot read {path}: {err}") from err
    if not isinstance(data, dict):
        raise MetricsFileError(f"{path}: expected a JSON object, got {type(data).__name__}")
    file_version(data, path)
    return {k: v for k, v in data.items() if k != VERSION_KEY}
