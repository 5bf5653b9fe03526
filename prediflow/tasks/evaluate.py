"""``evaluate``: full metrics + timing of a trained model file (``python evaluate.py ckpt=...``).

The model file (``<run>/checkpoints/prediflow.pt``) carries its resolved config, so the same
windows and protocol are rebuilt; ``n``, ``m``, ``agg``, ``n_steps`` and ``max_eval_windows`` may
be overridden. Writes ``<run dir>/metrics.json`` (:mod:`prediflow.report.schema`), plus a
``data`` block (:func:`data_record`): which data were evaluated, and whether they are the model's
training data. The evaluation runs on ``device=`` (default ``auto``: CUDA if available, else the
CPU; an explicit ``cuda`` on a machine without one is an error), and ``config.device`` records it.

Two ways to choose the data:

- the model's own data (default): the data module is composed from *this* repository's
  ``conf/data/<name>.yaml`` (``dataset=...``, default the name stored in the file, which must be
  one of those files), and only plain values (numbers, strings, lists of them) of the stored data
  config are laid over it, never a ``_target_``. The data signature must match: other data are
  refused.
- other data (``data=<name> data.source.root=DIR``, e.g. another lab's recordings): the data
  config is the one Hydra composed from ``conf/data/<name>.yaml`` and the command line. Only the
  model's window protocol (:data:`PROTOCOL_KEYS`) is laid over it. The data must have the
  model's layout (joints, keypoints when it conditions on them, frame rate, window lengths,
  DCT size; :func:`check_layout` names what differs); a WARNING and ``data.same_as_training`` in
  ``metrics.json`` say that the data differ. The kNN reference is skipped there (it would be
  fitted on the new data's train trials, which the model never saw), and with ``splits=[all]``.

``splits=[all]`` scores every window of every trial, whatever its split; ``splits=[ood]`` the
out-of-distribution trials of data that have some (``data.source.variation_split=ood`` of
``data=handover``), and is refused with a hint on data without. The networks come from
the fixed registry (:mod:`prediflow.models.registry`).
"""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from prediflow.data.catalog import compose_data_cfg, known_datasets
from prediflow.data.trial import Trial
from prediflow.data.windows import WindowSpec
from prediflow.modelfile import load_model_file
from prediflow.models.build import robot_conditioned
from prediflow.models.registry import check_plain
from prediflow.pipeline import load_pipeline
from prediflow.report.wandb_run import log_run_results
from prediflow.tasks.common import (
    apply_threads,
    build_loggers,
    check_splits,
    close_loggers,
    resolve_device,
    write_json,
)
from prediflow.tasks.scoring import evaluate_model, run_summary

log = logging.getLogger(__name__)

#: Data keys that are the model's, not the data's: a network is built for one window protocol.
PROTOCOL_KEYS = ("fps", "obs_seconds", "pred_seconds", "n_dct")

#: The facts of a layout a model and the data must share, with their names in error messages.
LAYOUT_FACTS = {
    "n_joints": "joint count",
    "n_keypoints": "keypoint count",
    "fps": "frame rate",
    "t_obs": "observation length",
    "t_pred": "prediction length",
    "n_dct": "DCT size",
}


def run(cfg: DictConfig) -> tuple[dict[str, Any], dict[str, Any]]:
    """Evaluate ``cfg.ckpt``; return ``(metrics, objects)``."""
    apply_threads(cfg)
    L.seed_everything(int(cfg.seed), workers=True)
    start = time.perf_counter()
    # Checked before any data are built: a bad device fails in a second, not after minutes.
    device = resolve_device(cfg.get("device", "auto"), key="device")
    splits = check_splits(cfg.splits)
    blob = load_model_file(cfg.ckpt)
    if blob["kind"] != "pipeline":
        raise ValueError(
            f"ckpt={cfg.ckpt} is a {blob['kind']} model file; evaluate.py evaluates a trained "
            "pipeline (<run>/checkpoints/prediflow.pt from train.py). Evaluate a predictor with "
            f"python pretrain.py mode=eval predictor.ckpt={cfg.ckpt}"
        )
    run_cfg = OmegaConf.create(blob["config"])
    run_cfg.eval.device = str(device)
    for key in ("n", "m"):
        if cfg.get(key) is not None:
            run_cfg.eval[key] = int(cfg[key])
    if cfg.get("agg") is not None:
        run_cfg.agg = cfg.agg
    if cfg.get("batch_size") is not None:
        run_cfg.eval.batch_size = int(cfg.batch_size)
    run_cfg.eval.splits = splits
    dm, data_cfg, note = eval_datamodule(cfg, blob, splits)
    run_cfg.data = data_cfg
    same = note is None
    if bool(run_cfg.eval.get("knn", True)) and (not same or "all" in splits):
        why = "the data differ" if not same else "splits include all (the train windows)"
        log.info("kNN reference skipped: %s", why)
        run_cfg.eval.knn = False
    model = load_pipeline(cfg.ckpt, map_location=device)
    if cfg.get("n_steps") is not None:
        if not hasattr(model.refiner, "n_steps"):
            raise ValueError("n_steps only applies to the flow refiner")
        model.refiner.n_steps = int(cfg.n_steps)
        if run_cfg.refiner.get("net"):
            run_cfg.refiner.net.n_steps = int(cfg.n_steps)
    metrics = evaluate_model(
        run_cfg, model, dm, int(run_cfg.eval.n), int(run_cfg.eval.m), str(run_cfg.agg)
    )
    metrics["config"] = run_summary(run_cfg)
    metrics["config"]["ckpt"] = str(Path(cfg.ckpt).resolve())
    metrics["data"] = data_record(dm, blob, splits, note)
    metrics["wall_s"] = time.perf_counter() - start
    out = write_json(Path(cfg.paths.output_dir) / "metrics.json", metrics)
    log.info("metrics written to %s", out)
    # No experiment logger unless the command adds one (python evaluate.py +logger=wandb ...).
    loggers = build_loggers(cfg)
    m, agg, seed = int(run_cfg.eval.m), str(run_cfg.agg), int(cfg.seed)
    log_run_results(loggers, metrics, model, dm, out.parent, m=m, agg=agg, seed=seed)
    close_loggers(loggers)
    return metrics, {"datamodule": dm, "model": model}


def eval_datamodule(
    cfg: DictConfig, blob: Mapping[str, Any], splits: list[str]
) -> tuple[Any, DictConfig, str | None]:
    """The set-up data module to evaluate ``blob`` on (see the module docstring).

    Args:
        cfg: the evaluate run's config (``data`` set for other data, else ``dataset``).
        blob: the loaded model file.
        splits: the splits to evaluate (they must have windows).

    Returns:
        ``(datamodule, its config, note)``; ``note`` is ``None`` on the model's training data,
        else the WARNING logged about the difference.

    Raises:
        ValueError: other data of another layout (:func:`check_layout`), or, without ``data=``,
            data with another signature than the model's.
    """
    other_data = cfg.get("data") is not None
    stored = blob["config"].get("data")
    if other_data:
        if cfg.get("dataset") is not None:
            raise ValueError(
                "pass data=<name> (other data) or dataset=<name> (the model's own), not both"
            )
        data_cfg = other_data_config(cfg, stored)
    else:
        data_cfg = eval_data_config(stored, cfg.get("dataset"), str(cfg.paths.cache_dir), cfg.ckpt)
    if cfg.get("max_eval_windows") is not None:
        data_cfg.max_eval_windows = int(cfg.max_eval_windows)
    with open_dict(data_cfg):
        data_cfg.required_splits = splits
    where = data_location(data_cfg)
    dm = instantiate(data_cfg)
    dm.prepare_data()
    if other_data:  # before setup: its own checks would not name the model's side
        uses_robot = robot_conditioned(blob["config"])
        data = trials_layout(
            dm.load_trials(), float(data_cfg.obs_seconds), float(data_cfg.pred_seconds), dm.n_dct
        )
        check_layout(blob["dims"], data, uses_robot, cfg.ckpt, where)
    dm.setup()
    if blob["data_signature"] == dm.signature():
        return dm, data_cfg, None
    if not other_data:
        raise ValueError(
            f"checkpoint {cfg.ckpt} was trained on data with signature "
            f"{blob['data_signature']!r}, but {where} has signature {dm.signature()!r} (another "
            "dataset, source config or window length). To evaluate it on other data of the same "
            "layout, pass data=<name> data.source.root=DIR (splits=[all] for every trial)."
        )
    note = (
        f"the data differ from the model's training data: evaluating on {where} "
        f"(signature {dm.signature()}), trained on {stored_name(stored)} "
        f"(signature {blob['data_signature']}); the numbers are not its test results"
    )
    log.warning("%s", note)
    return dm, data_cfg, note


def other_data_config(cfg: DictConfig, stored: Any) -> DictConfig:
    """``cfg.data`` (composed from ``conf/data`` and the command line) with the model's protocol.

    The model's :data:`PROTOCOL_KEYS` (from its stored data config, when they are plain
    numbers) replace the composed ones *before* interpolations are resolved, so a reader that
    resamples (``source.fps: ${..fps}``) reads the folder at the model's rate. Nothing else of the
    stored config is used.

    Args:
        cfg: the evaluate run's config (``cfg.data`` set).
        stored: the ``data`` entry of the model file's config (untrusted).

    Returns:
        The resolved data config, detached from ``cfg``.
    """
    full = copy.deepcopy(cfg)  # the data's interpolations (${seed}, ${paths...}) need the root
    data = full.data
    stored = stored if isinstance(stored, Mapping) else {}
    for key in PROTOCOL_KEYS:
        value = stored.get(key)
        if key not in data or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if data[key] != value:
            log.info("data.%s=%s -> %s: the model's window protocol", key, data[key], value)
        data[key] = value
    return OmegaConf.create(OmegaConf.to_container(data, resolve=True))


def data_location(data_cfg: DictConfig) -> str:
    """``data=<name>`` plus its folder (``data.source.root``) when it has one, for messages."""
    source = data_cfg.get("source")
    root = source.get("root") if isinstance(source, DictConfig) else None
    return f"data={data_cfg.get('name')} ({root})" if root else f"data={data_cfg.get('name')}"


def stored_name(stored: Any) -> str:
    """``data=<name>`` of a stored data config (``data=?`` if it names none)."""
    name = stored.get("name") if isinstance(stored, Mapping) else None
    return f"data={name if isinstance(name, str) else '?'}"


def model_layout(dims: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`LAYOUT_FACTS` of a model file's ``dims``."""
    return {key: dims.get(key) for key in LAYOUT_FACTS}


def trials_layout(
    trials: Sequence[Trial], obs_seconds: float, pred_seconds: float, n_dct: int
) -> dict[str, Any]:
    """The :data:`LAYOUT_FACTS` of trials cut into windows of ``obs_seconds + pred_seconds``.

    J, K and the rate are the first trial's (the data module checks that the others agree); K is
    ``None`` unless every trial has a robot/partner stream. The window lengths are in frames at
    the trials' own rate.
    """
    first = trials[0]
    has_robot = all(t.robot is not None for t in trials)
    spec = WindowSpec.from_seconds(obs_seconds, pred_seconds, first.fps)
    return {
        "n_joints": first.skeleton.n_joints,
        "n_keypoints": int(first.robot.shape[1]) if has_robot else None,
        "fps": float(first.fps),
        "t_obs": spec.t_obs,
        "t_pred": spec.t_pred,
        "n_dct": int(n_dct),
    }


def layout_differences(
    model: Mapping[str, Any], data: Mapping[str, Any], uses_robot: bool
) -> list[str]:
    """The :data:`LAYOUT_FACTS` keys in which the data differ from the model.

    Keypoints count only for a model that conditions on the robot/partner stream; the frame rate
    is compared to a millihertz.
    """
    keys = [k for k in LAYOUT_FACTS if k != "n_keypoints" or uses_robot]
    out = []
    for key in keys:
        a, b = model.get(key), data.get(key)
        if key == "fps" and a is not None and b is not None:
            if abs(float(a) - float(b)) > 1e-3:
                out.append(key)
        elif a != b:
            out.append(key)
    return out


def describe_layout(layout: Mapping[str, Any], with_keypoints: bool = True) -> str:
    """``"24 joints, 5 keypoints at 60 Hz (windows of 30 + 120 frames, 20 DCT coefficients)"``."""
    parts = [f"{layout.get('n_joints')} joints"]
    if with_keypoints:
        k = layout.get("n_keypoints")
        parts.append("no robot/partner stream" if k is None else f"{k} keypoints")
    fps = layout.get("fps")
    rate = f"{float(fps):g} Hz" if isinstance(fps, int | float) else "? Hz"
    return (
        f"{', '.join(parts)} at {rate} (windows of {layout.get('t_obs')} + "
        f"{layout.get('t_pred')} frames, {layout.get('n_dct')} DCT coefficients)"
    )


def check_layout(
    dims: Mapping[str, Any],
    data: Mapping[str, Any],
    uses_robot: bool,
    ckpt: str | Path,
    where: str,
) -> None:
    """Refuse data whose layout the model cannot read, naming what differs.

    Args:
        dims: the model file's ``dims``.
        data: :func:`trials_layout` of the data.
        uses_robot: whether the model conditions on the robot/partner stream.
        ckpt: the model file, for the message.
        where: the data (:func:`data_location`), for the message.

    Raises:
        ValueError: e.g. ``... (different joint count, frame rate): the model expects 24 joints
            at 60 Hz (...); data=npz (DIR) has 20 joints at 30 Hz (...)``.
    """
    model = model_layout(dims)
    differ = layout_differences(model, data, uses_robot)
    if differ:
        raise ValueError(
            f"{where} does not fit the model {ckpt} (different "
            f"{', '.join(LAYOUT_FACTS[k] for k in differ)}): the model expects "
            f"{describe_layout(model, uses_robot)}; {where} has "
            f"{describe_layout(data, uses_robot)}"
        )


def data_record(
    dm: Any, blob: Mapping[str, Any], splits: Sequence[str], note: str | None
) -> dict[str, Any]:
    """The ``data`` block of ``metrics.json``: what was evaluated, against what it was trained on.

    Keys: ``name``, ``root`` (the folder, ``None`` for generated data), ``signature``,
    ``trained_on`` (``name``, ``signature``), ``same_as_training``, ``note`` (``None`` on the
    training data), and per evaluated split its ``trials`` and ``windows`` counts.
    """
    root = dm.source.get("root") if isinstance(dm.source, Mapping) else None
    stored = blob["config"].get("data")
    return {
        "name": dm.name,
        "root": None if root is None else str(Path(root).resolve()),
        "signature": dm.signature(),
        "trained_on": {
            "name": stored.get("name") if isinstance(stored, Mapping) else None,
            "signature": blob["data_signature"],
        },
        "same_as_training": blob["data_signature"] == dm.signature(),
        "note": note,
        "trials": {s: len(dm.split_trials(s)) for s in splits},
        "windows": {s: len(dm.eval_dataset(s)) for s in splits},
    }


# Keys of a stored data config that are never laid over the current one: code (``_target_`` and
# Hydra's other special keys are refused anyway), names, and paths of the training machine.
_LOCAL_KEYS = frozenset({"name", "cache_dir", "root"})


def overlay_plain(base: DictConfig, stored: Any, where: str = "data") -> None:
    """Copy the stored config's plain values onto ``base``, for keys ``base`` already has.

    Only scalars and lists of scalars are copied; mappings recurse; ``_``-prefixed keys
    (``_target_``, ``_args_``, ...) and :data:`_LOCAL_KEYS` are skipped, so nothing read from a
    model file can choose what is built.
    """
    if not isinstance(stored, dict):
        return
    for key, value in stored.items():
        if not isinstance(key, str) or key.startswith("_") or key in _LOCAL_KEYS:
            continue
        if key not in base:
            continue
        current = base[key]
        if isinstance(value, dict):
            if isinstance(current, DictConfig):
                overlay_plain(current, value, f"{where}.{key}")
            continue
        try:
            check_plain(value, f"{where}.{key}")
        except ValueError as err:
            log.warning("ignoring stored %s: %s", f"{where}.{key}", err)
            continue
        base[key] = value


def eval_data_config(
    stored: Any, dataset: str | None, cache_dir: str, ckpt: str | Path
) -> DictConfig:
    """The data config to evaluate a model file on (see the module docstring).

    Args:
        stored: the ``data`` entry of the model file's config (untrusted).
        dataset: ``conf/data`` name to use; ``None``: the stored ``data.name``.
        cache_dir: the current run's cache root.
        ckpt: the model file, for error messages.
    """
    name = dataset or (stored.get("name") if isinstance(stored, dict) else None)
    if not isinstance(name, str):
        raise ValueError(f"checkpoint {ckpt} names no dataset; pass dataset=<conf/data name>")
    if name not in known_datasets():
        raise ValueError(
            f"checkpoint {ckpt} was trained on dataset {name!r}, which is not one of this "
            f"repository's conf/data files {known_datasets()}; pass dataset=<name>"
        )
    data = compose_data_cfg(name, [f"paths.cache_dir={cache_dir}"])
    if OmegaConf.is_missing(data.source, "root"):  # the training machine's folder is not used
        raise ValueError(
            f"data={name} reads a folder, and a model file's paths are never used: pass "
            f"data={name} data.source.root=DIR (the folder to evaluate on)"
        )
    OmegaConf.resolve(data)
    overlay_plain(data, stored)
    return data
