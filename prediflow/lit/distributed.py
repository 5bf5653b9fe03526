"""Several processes, one run: what the train and pretrain tasks do around a DDP ``fit``.

With ``trainer=ddp`` every rank runs the whole task. Lightning's launcher re-executes the command
in ranks 1.. (``LOCAL_RANK=1 python train.py ...``) when the first DDP ``fit`` starts; SLURM
(``hydra/launcher=slurm_ddp``) and torchrun start every rank at once. Around ``fit``:

- A predictor missing from the cache is trained once, by rank 0, in one process
  (:func:`single_process`), under the cache's file lock. The other ranks wait for the cache file
  and read it (:func:`wait_for_rank_zero`); a re-executed rank finds it already written.
- Each rank draws its own noise and augmentations in every epoch (:class:`RankSeed`), as
  DiT's training does: with the same seed everywhere, rank r's half of the global batch would
  see the very noise that rank 0's half sees.
- After ``fit`` every rank leaves the process group (:func:`leave_process_group`); then rank 0
  alone writes the model file, evaluates and writes ``metrics.json``. The evaluation's
  torchmetrics states would otherwise wait, in a collective, for ranks that have returned.
- A local multirun is refused (:func:`check_launch`): a re-executed rank would run the whole
  sweep again, into other folders.
"""

from __future__ import annotations

import copy
import logging
import os
import random
import time
from collections.abc import Callable
from typing import Any, TypeVar

import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig, open_dict

log = logging.getLogger(__name__)

T = TypeVar("T")

# The environment variables a launcher sets for each process's rank, in the order Lightning
# reads them (lightning.fabric.utilities.rank_zero): torchrun's RANK, the subprocess launcher's
# LOCAL_RANK, SLURM's task id, LSF's.
RANK_VARIABLES = ("RANK", "LOCAL_RANK", "SLURM_PROCID", "JSM_NAMESPACE_RANK")

# Strategies that run one process per device.
_MULTI_PROCESS = ("ddp", "fsdp", "deepspeed")


def process_rank() -> int:
    """This process's rank as its launcher set it (0 outside a distributed launch).

    Read from the environment, so it is known before any trainer exists: a rank re-executed by
    Lightning has ``LOCAL_RANK``, a SLURM task ``SLURM_PROCID``, a torchrun worker ``RANK``.
    """
    for key in RANK_VARIABLES:
        value = os.environ.get(key)
        if value is not None and value.strip().lstrip("-").isdigit():
            return int(value)
    return 0


def is_multi_process(trainer_cfg: Any) -> bool:
    """Whether a trainer config runs one process per device (``strategy: ddp``, ``fsdp``...)."""
    strategy = (trainer_cfg or {}).get("strategy")
    return isinstance(strategy, str) and strategy.startswith(_MULTI_PROCESS)


def single_process(cfg: DictConfig) -> DictConfig:
    """``cfg`` with a one-process trainer, for a fit that must run once (a cached predictor).

    Returns ``cfg`` itself unless its trainer is multi-process; else a copy whose trainer keeps
    the accelerator and precision but runs one device (``strategy: auto, devices: 1,
    num_nodes: 1``, no SyncBatchNorm).
    """
    if not is_multi_process(cfg.get("trainer")):
        return cfg
    out = copy.deepcopy(cfg)
    with open_dict(out):
        out.trainer.strategy = "auto"
        out.trainer.devices = 1
        out.trainer.num_nodes = 1
        out.trainer.sync_batchnorm = False
    return out


def accelerator_defaults(trainer_cfg: Any) -> dict[str, Any]:
    """Values for ``precision`` and ``sync_batchnorm`` left null ("by accelerator").

    ``conf/trainer/ddp.yaml`` leaves both null: on a GPU that means ``bf16-mixed`` and
    SyncBatchNorm, on a CPU (gloo) ``32-true`` and plain BatchNorm (torch's SyncBatchNorm runs on
    CUDA only, and bf16 autocast on a CPU is slower than fp32). A value given in the config is
    kept. Returns the keyword arguments to pass to the trainer (empty when none is null).
    """
    trainer_cfg = trainer_cfg or {}
    accelerator = str(trainer_cfg.get("accelerator") or "auto").lower()
    gpu = accelerator in ("gpu", "cuda") or (accelerator == "auto" and torch.cuda.is_available())
    defaults = {"precision": "bf16-mixed" if gpu else "32-true", "sync_batchnorm": gpu}
    chosen = {k: v for k, v in defaults.items() if k in trainer_cfg and trainer_cfg[k] is None}
    if chosen:
        log.info("trainer settings by accelerator (%s): %s", "gpu" if gpu else "cpu", chosen)
    return chosen


def check_launch(trainer: L.Trainer) -> None:
    """Refuse a multi-process trainer that Lightning would launch inside a local multirun.

    Lightning's launcher re-executes ``sys.argv`` in ranks 1..; inside ``-m`` with the basic
    (or joblib) launcher that is the whole sweep again, in other output folders, and the next
    job of the sweep finds no rank to join. SLURM and torchrun start the ranks themselves, so
    ``hydra/launcher=slurm_ddp`` sweeps are fine.

    Raises:
        ValueError: for such a launch, naming what to run instead.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode
    from lightning.fabric.plugins.environments import LightningEnvironment

    if trainer.world_size <= 1 or not HydraConfig.initialized():
        return
    if HydraConfig.get().mode != RunMode.MULTIRUN:
        return
    if isinstance(trainer.strategy.cluster_environment, LightningEnvironment):
        raise ValueError(
            f"trainer.strategy={trainer.strategy.__class__.__name__} with {trainer.world_size} "
            "processes inside a local multirun (-m): Lightning re-executes the command in each "
            "rank, which would run the whole sweep again. Run the jobs one at a time, or sweep "
            "on SLURM (hydra/launcher=slurm_ddp), where every rank is started by the scheduler."
        )


def leave_process_group() -> int:
    """End the DDP process group after ``fit`` (every rank calls it, so the barrier is met).

    Returns:
        This process's global rank in the group it left; :func:`process_rank` when there was
        none (a single-process run, where this is a no-op).
    """
    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()):
        return process_rank()
    rank = dist.get_rank()
    if dist.get_backend() == "nccl" and torch.cuda.is_available():
        dist.barrier(device_ids=[torch.cuda.current_device()])
    else:
        dist.barrier()
    dist.destroy_process_group()
    return rank


def wait_for_rank_zero(
    read: Callable[[], T | None],
    lock: Callable[[], Any],
    what: str,
    poll_s: float = 5.0,
    report_s: float = 300.0,
) -> T:
    """Wait (without a time limit) until ``read()`` finds what rank 0 writes, and return it.

    Args:
        read: returns the object (e.g. a cached predictor), or ``None`` while it is missing.
        lock: the context manager rank 0 holds while it trains and writes (the cache lock), so
            a file is read once it is complete, and a wait costs no polling while rank 0 works.
        what: named in the progress log line.
        poll_s: seconds between tries while rank 0 has not taken the lock yet.
        report_s: seconds between "still waiting" log lines.
    """
    start = last = time.monotonic()
    while True:
        with lock():
            found = read()
        if found is not None:
            return found
        if time.monotonic() - last >= report_s:
            last = time.monotonic()
            log.info(
                "rank %d: waiting for rank 0 to train %s (%.0f s)",
                process_rank(),
                what,
                last - start,
            )
        time.sleep(poll_s)


def rank_seed(seed: int, epoch: int, rank: int) -> int:
    """The seed of one rank's epoch: a pure function of the run seed, the epoch and the rank."""
    return int(np.random.SeedSequence([seed, epoch, rank]).generate_state(1)[0])


class RankSeed(L.Callback):
    """In a multi-process fit, reseed every rank at each epoch start from (seed, epoch, rank).

    Each rank then draws its own noise, diffusion/flow times and augmentations, and a resumed
    epoch draws what it drew before (the ``last.ckpt`` holds rank 0's random states only). A
    single-process fit is left untouched.

    Args:
        seed: the run seed (``cfg.seed``).
    """

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.world_size <= 1:
            return
        value = rank_seed(self.seed, trainer.current_epoch, trainer.global_rank)
        torch.manual_seed(value)
        np.random.seed(value % 2**32)
        random.seed(value)
        generator = getattr(getattr(trainer, "datamodule", None), "generator", None)
        if isinstance(generator, torch.Generator):
            generator.manual_seed(value)
