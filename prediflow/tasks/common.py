"""Pieces shared by the train, pretrain and evaluate tasks."""

from __future__ import annotations

import hashlib
import json
import logging
import math
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, ProgressBar
from omegaconf import DictConfig

from prediflow.data.datamodule import EVAL_SPLITS
from prediflow.lit.csv_logger import ResumableCSVLogger
from prediflow.lit.resume import resume_path
from prediflow.models.build import plain, robot_conditioned
from prediflow.report.runs import REFINER_NAMES
from prediflow.report.schema import write_metrics
from prediflow.report.summary import format_summary, run_files

log = logging.getLogger(__name__)

#: The ``refiner=`` names a run accepts: those the report has paper names for, and ``none``.
REFINERS = (*dict.fromkeys(name for name, _ in REFINER_NAMES), "none")


def config_hash(obj: Any) -> str:
    """Short stable hash of a (resolved) config fragment."""
    return hashlib.sha1(json.dumps(plain(obj), sort_keys=True).encode()).hexdigest()[:10]


def check_run_config(cfg: DictConfig) -> None:
    """Fail early, naming the key, on configurations that cannot run."""
    refiner = cfg.get("refiner")
    name = None if refiner is None else refiner.get("name")
    if name is not None and name not in REFINERS:
        raise ValueError(f"refiner={name!r} is unknown; choose one of {REFINERS}")
    ev = cfg.eval
    for key in ("n", "m", "val_n", "val_m"):
        if int(ev[key]) < 1:
            raise ValueError(f"eval.{key} must be >= 1 (N and M count samples), got {ev[key]}")
    if cfg.agg not in ("mean", "all"):
        raise ValueError(f"agg must be 'mean' or 'all', got {cfg.agg!r}")
    if robot_conditioned(cfg) and cfg.data.get("n_keypoints") is None:
        raise ValueError(
            f"robot_cond=true but data={cfg.data.name} has no robot/partner stream "
            "(data.n_keypoints is null); run with robot_cond=false"
        )


def run_label(task_name: str, override_dirname: str | None) -> str:
    """A run's name for experiment loggers: the task and its overrides.

    Args:
        task_name: ``train``, ``pretrain`` or ``evaluate``.
        override_dirname: Hydra's ``hydra.job.override_dirname`` (sorted ``key=value`` pairs,
            comma-separated, without the keys excluded in ``conf/hydra/default.yaml``).

    Returns:
        E.g. ``"train experiment=cpu refiner=det"``, or just ``"train"`` without overrides.
    """
    overrides = (override_dirname or "").replace(",", " ").strip()
    return f"{task_name} {overrides}" if overrides else task_name


def hydra_override_dirname() -> str | None:
    """``hydra.job.override_dirname`` of the current Hydra run, ``None`` outside one."""
    if not HydraConfig.initialized():
        return None
    return HydraConfig.get().job.get("override_dirname")


def config_choice(group: str) -> str | None:
    """The option chosen for a config group in the current Hydra run (``size`` -> ``paper``)."""
    if not HydraConfig.initialized():
        return None
    value = HydraConfig.get().runtime.choices.get(group)
    return None if value is None else str(value)


def training_device(accelerator: str | None) -> str:
    """Where a trainer with this accelerator trains: ``cuda``, ``cpu``, ... (never raises)."""
    acc = str(accelerator or "auto").lower()
    if acc == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return "cuda" if acc == "gpu" else acc


def build_loggers(cfg: DictConfig) -> list[Any]:
    """Instantiate every logger of ``cfg.logger`` (CSV, W&B offline, ...).

    A logger whose ``name`` is null (W&B's, ``conf/logger/wandb.yaml``) is named after the run
    (:func:`run_label`), so the runs of a sweep are told apart.
    """
    lcfg = cfg.get("logger") or {}
    label = run_label(str(cfg.get("task_name", "run")), hydra_override_dirname())
    loggers = []
    for v in lcfg.values():
        if v is None or "_target_" not in v:
            continue
        named = {"name": label} if "name" in v and v.name is None else {}
        loggers.append(instantiate(v, **named))
    return loggers


def build_callbacks(cfg: DictConfig) -> list[Any]:
    """Instantiate every callback of ``cfg.callbacks``."""
    ccfg = cfg.get("callbacks") or {}
    return [instantiate(v) for v in ccfg.values() if v is not None and "_target_" in v]


def val_interval(trainer_cfg: Any, max_epochs: int) -> dict[str, Any]:
    """``check_val_every_n_epoch`` for a fit of ``max_epochs`` epochs, as trainer keywords.

    The config's k is kept when it divides ``max_epochs``; otherwise the fit validates every
    epoch, so its last epoch is always validated (the plateau stop, the best weights and the
    learning curve need that; a 1-epoch stage would otherwise never validate). ``null`` (val by
    steps, ``val_check_interval``) is left alone. Returns ``{}`` when nothing changes.

    Raises:
        ValueError: for a k that is not a positive integer.
    """
    k = (trainer_cfg or {}).get("check_val_every_n_epoch", 1)
    if k is None:
        return {}
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"trainer.check_val_every_n_epoch must be a positive integer, got {k!r}")
    if k == 1 or max_epochs % k == 0:
        return {}
    log.info(
        "validating every epoch: trainer.check_val_every_n_epoch=%d does not divide max_epochs=%d",
        k,
        max_epochs,
    )
    return {"check_val_every_n_epoch": 1}


def apply_threads(cfg: DictConfig) -> None:
    """Set torch's intra-op thread count from ``cfg.threads`` (``None``: leave torch's default)."""
    threads = cfg.get("threads")
    if threads is None:
        return
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive integer or null, got {threads!r}")
    torch.set_num_threads(threads)


def auto_resume(cfg: DictConfig, ckpt_dir: Path, fingerprint: str, what: str = "") -> Path | None:
    """With ``resume=auto`` (the default), the ``last.ckpt`` a killed fit of this config left.

    ``what`` names the fit in the log line ("resuming <what> from <path>").
    """
    if str(cfg.get("resume", "auto")) != "auto":
        return None
    path = resume_path(ckpt_dir, fingerprint)
    if path is not None:
        log.info("resuming %sfrom %s", f"{what} " if what else "", path)
    return path


def reseed(seed: int, dm: Any | None = None) -> None:
    """Seed every global generator and the data module's augmentation generator.

    Called at each point after which a run must not depend on what came before (e.g. whether
    its predictor was trained in this process or read from the cache).
    """
    L.seed_everything(seed, workers=True, verbose=False)
    if dm is not None and hasattr(dm, "reseed"):
        dm.reseed()


def close_loggers(loggers: list[Any]) -> None:
    """Finish W&B runs so the next job of a multirun (same process) starts a fresh one."""
    for lg in loggers:
        experiment = getattr(lg, "_experiment", None)
        if experiment is not None and hasattr(experiment, "finish"):
            experiment.finish()


class FinishLoggers(Callback):
    """Finish the W&B runs of a fit's own loggers when the fit ends (or fails).

    A predictor stage trained inside another run gets its own offline W&B run; an unfinished
    one would be reused, with a warning, by the next ``WandbLogger`` of the process.
    """

    def _finish(self, trainer: Any) -> None:
        close_loggers(list(trainer.loggers))

    def teardown(self, trainer: Any, pl_module: Any, stage: str) -> None:
        self._finish(trainer)

    def on_exception(self, trainer: Any, pl_module: Any, exception: BaseException) -> None:
        self._finish(trainer)


def stage_logging(
    cfg: DictConfig, out_dir: Path, loggers: list[Any] | None, callbacks: list[Any] | None
) -> tuple[list[Any], list[Any]]:
    """Loggers and callbacks of one predictor training stage.

    Args:
        cfg: the run config (``logger``, ``callbacks``, ``task_name``).
        out_dir: the stage's folder (its CSV log goes to ``<out_dir>/csv``).
        loggers: the run's loggers (``pretrain.py``), or ``None`` for a stage trained inside
            another run (the auto-trained teacher, the one-step stage).
        callbacks: the callbacks given for the stage, if any.

    Returns:
        ``(loggers, callbacks)``. Without given loggers: a CSV log (read by the learning-curve
        report) and, if the run logs to W&B, an offline W&B run named ``<run> / <stage>`` in
        the run's own W&B folder (``logger.wandb.save_dir``), finished when the fit ends.
        Without a progress bar among ``callbacks``: the run's ``callbacks.progress`` (a rich
        bar on a terminal, heartbeat lines otherwise).
    """
    callbacks = list(callbacks or [])
    progress = (cfg.get("callbacks") or {}).get("progress")
    has_bar = any(isinstance(c, ProgressBar) for c in callbacks)
    if not has_bar and progress is not None and "_target_" in progress:
        callbacks.append(instantiate(progress))
    if loggers is not None:
        return list(loggers), callbacks
    own: list[Any] = [ResumableCSVLogger(str(out_dir), name="csv", version="")]
    wandb = (cfg.get("logger") or {}).get("wandb")
    if wandb is not None and "_target_" in wandb:
        label = run_label(str(cfg.get("task_name", "run")), hydra_override_dirname())
        stage = out_dir.name.removeprefix(".train-")
        own.append(instantiate(wandb, name=f"{label} / {stage}"))
        callbacks.append(FinishLoggers())
    return own, callbacks


# The paper recipe's refiner step on a CPU, extrapolated from docs/results.md (stop 12): the
# size=cpu refiner step (batch 256) is 14.2 GFLOP and runs at 6.4 steps/s on 2 cores (~90 GFLOP/s,
# the fp32 roofline); a 7 x 512 refiner at batch 64 is ~9x that work per step, ~1.5 s a step.
PAPER_CPU_S_PER_STEP = 1.5


def paper_recipe_warning(size: str | None, device: str, cfg: DictConfig) -> str | None:
    """The warning for a paper-size run about to train on a CPU, or ``None``.

    Args:
        size: the ``size`` config choice (``paper``, ``cpu``, ``tiny``).
        device: where training runs (``cpu``, ``cuda``, ...; see :func:`training_device`).
        cfg: the run config (``trainer.max_epochs``, ``data.samples_per_epoch``,
            ``data.batch_size`` give the step count).
    """
    if size != "paper" or device != "cpu":
        return None
    epochs = int(cfg.trainer.get("max_epochs") or 0)
    per_epoch = math.ceil(int(cfg.data.samples_per_epoch) / int(cfg.data.batch_size))
    steps = epochs * per_epoch
    days = steps * PAPER_CPU_S_PER_STEP / 86400.0
    return (
        f"size=paper is the paper's recipe ({epochs} epochs x {per_epoch} steps = {steps:,} "
        "refiner steps, after a predictor trained for up to 3000 epochs when none is cached). "
        f"It needs a GPU (trainer=gpu). On a CPU the refiner alone would take ~{days:.0f} days "
        "(extrapolated from docs/results.md), the whole run weeks to months. For a CPU run use "
        "experiment=cpu (tens of minutes on 2 cores; measured: see docs/results.md)."
    )


def resolve_device(
    requested: str | None, accelerator: str | None = "auto", key: str = "eval.device"
) -> Any:
    """The torch device an evaluation runs on.

    Args:
        requested: ``eval.device`` / ``device=``: ``"auto"`` or ``None`` (follow
            ``accelerator``), or a torch device string (``"cpu"``, ``"cuda"``, ``"cuda:1"``).
        accelerator: the trainer's accelerator (``trainer.accelerator``): ``gpu``/``cuda``
            give ``cuda``, ``cpu`` gives ``cpu``, ``auto`` gives ``cuda`` if available else
            ``cpu``.
        key: the config key named in error messages.

    Returns:
        A ``torch.device``.

    Raises:
        ValueError: for an unknown device string, a device that cannot run an evaluation
            (``meta``), or CUDA when it is not available.
    """
    name = "auto" if requested is None else str(requested)
    what = f"{key}={name}"
    if name == "auto":
        acc = str(accelerator or "auto").lower()
        name = training_device(acc)
        what = f"{key}=auto ({name}, from trainer.accelerator={acc})"
    try:
        device = torch.device(name)
    except RuntimeError as err:
        raise ValueError(f"{what}: not a torch device ({err})") from None
    if device.type not in ("cpu", "cuda", "mps"):
        raise ValueError(f"{what}: cannot run an evaluation; use cpu or cuda")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"{what}: CUDA is not available here; use cpu")
    count = torch.cuda.device_count() if device.type == "cuda" else 0
    if device.type == "cuda" and device.index is not None and device.index >= count:
        raise ValueError(f"{what}: this machine has {count} GPU(s)")
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"{what}: MPS is not available here")
    return device


def eval_device(cfg: DictConfig) -> Any:
    """The evaluation device of a run: ``eval.device``, default the trainer's accelerator."""
    trainer = cfg.get("trainer") or {}
    return resolve_device(cfg.eval.get("device"), trainer.get("accelerator", "auto"))


def report_results(metrics: dict[str, Any], out_dir: str | Path) -> str:
    """Log the end-of-run results table and the run's files; return the text."""
    files = run_files(out_dir)
    ckpt = (metrics.get("config") or {}).get("ckpt")
    if ckpt:  # evaluate.py: the model file it read lives elsewhere
        files.insert(1, ("evaluated model", str(ckpt)))
    text = format_summary(metrics, files)
    log.info("results\n%s", text)
    return text


def write_json(path: str | Path, obj: dict[str, Any]) -> Path:
    """Write a run's ``metrics.json`` (:func:`prediflow.report.schema.write_metrics`)."""
    return write_metrics(path, obj)


def check_splits(splits: Any, key: str = "splits") -> list[str]:
    """``splits`` as a list of :data:`~prediflow.data.datamodule.EVAL_SPLITS` names.

    Args:
        splits: the split names asked for.
        key: the config key they came from (``splits`` of evaluate.py, ``eval.splits``).

    Raises:
        ValueError: empty, or naming another split.
    """
    names = [str(s) for s in (splits or [])]
    bad = [s for s in names if s not in EVAL_SPLITS]
    if not names or bad:
        raise ValueError(
            f"{key}={names}: give one or more of {list(EVAL_SPLITS)} (ood: the "
            "out-of-distribution trials, where the data have some; all: every window of every "
            "trial, whatever its split)"
        )
    return list(dict.fromkeys(names))


def setup_data(cfg: DictConfig) -> Any:
    """Instantiate and set up the datamodule of ``cfg.data``.

    The splits of ``eval.splits`` are required besides train, val and test, so a run asking
    for a split the data lack (e.g. ``ood``) fails here, before any training.
    """
    ev = cfg.get("eval") or {}
    splits = check_splits(ev.get("splits", ["val", "test"]), key="eval.splits")
    required = list(dict.fromkeys(["train", "val", "test", *splits]))
    dm = instantiate(cfg.data, required_splits=required)
    dm.prepare_data()
    dm.setup()
    return dm
