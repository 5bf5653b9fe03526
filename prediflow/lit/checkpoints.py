"""Self-contained model files: config + weights, loadable with ``torch.load(weights_only=True)``.

A ``prediflow.pt`` file holds plain containers and tensors only::

    {"format": "prediflow/1", "kind": "predictor" | "pipeline", "config": {...resolved run cfg...},
     "data_signature": str, "dims": {"t_obs", "t_pred", "n_coeffs", "n_joints", "n_keypoints"},
     "predictor": state_dict, "refiner": state_dict | None}

so a trained model is rebuilt from its own config with no pickled Python objects.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import nn

FORMAT = "prediflow/1"


def save_model_file(
    path: str | Path,
    kind: str,
    config: dict[str, Any],
    data_signature: str,
    dims: dict[str, Any],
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
        "dims": dims,
        "predictor": _unwrap(predictor).state_dict(),
        "refiner": None if refiner is None else refiner.state_dict(),
    }
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(blob, tmp)
    tmp.replace(path)
    return path


def _unwrap(module: nn.Module) -> nn.Module:
    return getattr(module, "predictor", module)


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
        raise ValueError(f"checkpoint {path} has format {got!r}, expected {FORMAT!r}")
    return blob


def check_data_signature(blob: dict[str, Any], expected: str, path: str | Path) -> None:
    """Refuse a checkpoint trained on other data (another dataset or window protocol)."""
    got = blob.get("data_signature")
    if got != expected:
        raise ValueError(
            f"checkpoint {path} was trained on data with signature {got!r}, but the current data"
            f" has signature {expected!r} (another dataset, source config or window length). "
            "Use predictor.ckpt=auto to train a matching predictor."
        )


def load_pipeline(path: str | Path, map_location: str | torch.device = "cpu"):  # noqa: ANN201
    """Rebuild a :class:`~prediflow.pipeline.PrediFlow` from a pipeline model file."""
    from prediflow.models.predictors.base import FrozenPredictor
    from prediflow.pipeline import PrediFlow
    from prediflow.tasks.build import build_predictor_net, build_refiner_net

    blob = load_model_file(path, map_location)
    cfg, dims = blob["config"], blob["dims"]
    predictor = build_predictor_net(cfg["predictor"], dims)
    predictor.load_state_dict(blob["predictor"])
    refiner = None
    if blob.get("refiner") is not None:
        refiner = build_refiner_net(cfg["refiner"], dims, bool(cfg["robot_cond"]))
        refiner.load_state_dict(blob["refiner"])
    model = PrediFlow(
        FrozenPredictor(predictor),
        refiner,
        dims["t_obs"],
        dims["t_pred"],
        dims["n_coeffs"],
        bool(cfg.get("robot_cond", False)) and refiner is not None,
    )
    return model.to(map_location).eval()
