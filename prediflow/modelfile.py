"""Self-contained model files: config + weights, loadable with ``torch.load(weights_only=True)``.

A ``prediflow.pt`` file holds plain containers and tensors only::

    {"format": "prediflow/1", "kind": "predictor" | "pipeline", "config": {...resolved run cfg...},
     "data_signature": str, "dims": {"t_obs", "t_pred", "n_dct", "n_joints", "n_keypoints"},
     "predictor": state_dict, "refiner": state_dict | None}

so a trained model is rebuilt from its own config with no pickled Python objects
(:func:`prediflow.pipeline.load_pipeline`; ``dims`` is :class:`~prediflow.models.build.Dims`).

A model file is untrusted data. :func:`load_model_file` checks its structure (plain values only,
no OmegaConf interpolations, tensors in the state dicts) and the networks are rebuilt from the
fixed registry of :mod:`prediflow.models.registry`: no string in the file is ever imported or
called.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from prediflow.models.build import Dims
from prediflow.models.predictors.base import unwrap

FORMAT = "prediflow/1"


def save_model_file(
    path: str | Path,
    kind: str,
    config: dict[str, Any],
    data_signature: str,
    dims: Dims | Mapping[str, Any],
    predictor: nn.Module,
    refiner: nn.Module | None = None,
) -> Path:
    """Write a model file atomically (a crash mid-write never leaves a truncated file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "format": FORMAT,
        "kind": kind,
        "config": config,
        "data_signature": data_signature,
        "dims": Dims.of(dims).as_dict(),
        "predictor": unwrap(predictor).state_dict(),
        "refiner": None if refiner is None else refiner.state_dict(),
    }
    return replace_atomically(lambda tmp: torch.save(blob, tmp), path)


def replace_atomically(write: Any, path: str | Path) -> Path:
    """Call ``write(tmp_path)`` on a temp file beside ``path``, fsync it, rename onto ``path``.

    The temp file is ``.<name>.<pid>.tmp``; :func:`prediflow.lit.resume.remove_stale_temps`
    relies on that name to clean up after a killed writer.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_model_file(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a model file safely; raise ``ValueError`` naming the file if it is not one.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: unreadable, truncated, not a prediflow model file, or of another format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        blob = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # truncated zip, pickle with disallowed globals, random bytes...
        raise ValueError(
            f"checkpoint {path} is corrupt or not a prediflow model file: {err}"
        ) from err
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        if isinstance(blob, dict) and "pytorch-lightning_version" in blob:
            raise ValueError(
                f"{path} is a Lightning training checkpoint (last.ckpt), not a prediflow model "
                "file: resume training with ckpt_path=<it>, or evaluate <run>/checkpoints/"
                "prediflow.pt"
            )
        raise ValueError(f"checkpoint {path} has format {got!r}, expected {FORMAT!r}")
    check_blob(blob, path)
    blob["dims"] = current_dims(blob["dims"])
    return blob


#: Names a model file's ``dims`` used before they were renamed, with their current names
#: (``n_coeffs`` was the model layer's name for the data config's ``n_dct``).
LEGACY_DIMS = {"n_coeffs": "n_dct"}


def current_dims(dims: Mapping[str, Any]) -> dict[str, Any]:
    """A stored ``dims`` mapping with legacy names (:data:`LEGACY_DIMS`) renamed.

    Raises:
        ValueError: if a legacy name and its current name are both present.
    """
    out = dict(dims)
    for old, new in LEGACY_DIMS.items():
        if old in out:
            if new in out:
                raise ValueError(f"dims hold both {old!r} and its current name {new!r}")
            out[new] = out.pop(old)
    return out


def check_stored_config(obj: Any, where: str) -> None:
    """Raise unless ``obj`` is built of dicts with string keys, lists and plain scalars.

    Strings may not hold OmegaConf interpolations (``${...}``): a stored config is resolved
    before it is saved, so one would only come from a crafted file (``${oc.env:...}``).
    """
    if isinstance(obj, dict):
        for key, value in obj.items():
            if not isinstance(key, str):
                raise ValueError(f"{where}: non-string key {key!r}")
            check_stored_config(value, f"{where}.{key}")
    elif isinstance(obj, list | tuple):
        for i, value in enumerate(obj):
            check_stored_config(value, f"{where}[{i}]")
    elif isinstance(obj, str):
        if "${" in obj:
            raise ValueError(f"{where}: interpolation {obj!r} is not allowed in a model file")
    elif not isinstance(obj, bool | int | float | type(None)):
        raise ValueError(f"{where}: {type(obj).__name__} is not a plain value")


def check_blob(blob: dict[str, Any], path: str | Path) -> None:
    """Check a model file's structure; ``ValueError`` naming the file and the entry if off."""
    try:
        if blob.get("kind") not in ("predictor", "pipeline"):
            raise ValueError(f"kind {blob.get('kind')!r} is not 'predictor' or 'pipeline'")
        for key in ("config", "dims"):
            if not isinstance(blob.get(key), dict):
                raise ValueError(f"{key} must be a mapping")
            check_stored_config(blob[key], key)
        if not isinstance(blob.get("data_signature"), str):
            raise ValueError("data_signature must be a string")
        for key, value in blob["dims"].items():
            if key == "fps":
                ok = isinstance(value, int | float) and not isinstance(value, bool)
            else:
                ok = value is None or (isinstance(value, int) and not isinstance(value, bool))
            if not ok or (isinstance(value, int | float) and value <= 0):
                raise ValueError(f"dims.{key}={value!r} is not a positive number")
        for key in ("predictor", "refiner"):
            state = blob.get(key)
            if state is None and key == "refiner":
                continue
            if not isinstance(state, dict) or not all(
                isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
            ):
                raise ValueError(f"{key} must be a state dict of tensors")
    except ValueError as err:
        raise ValueError(f"checkpoint {path} is not a valid prediflow model file: {err}") from err


def check_data_signature(blob: dict[str, Any], expected: str, path: str | Path) -> None:
    """Refuse a checkpoint trained on other data (another dataset or window protocol)."""
    got = blob.get("data_signature")
    if got != expected:
        raise ValueError(
            f"checkpoint {path} was trained on data with signature {got!r}, but the current data"
            f" has signature {expected!r} (another dataset, source config or window length). "
            "Use predictor.ckpt=auto to train a matching predictor."
        )
