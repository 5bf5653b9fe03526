"""Training that loses at most one epoch: safe checkpoint I/O and a resumable ``last.ckpt``.

- :class:`SafeCheckpointIO` writes every Lightning checkpoint to a temporary file *next to* its
  target and renames it (a ``kill -9`` mid-write leaves the previous file intact and no stray
  file in the system temp dir), and reads checkpoints with ``torch.load(weights_only=True)``.
- :class:`EpochCheckpoint` writes ``<dir>/last.ckpt`` at the end of *every* training epoch,
  independently of any "best" checkpoint, and carries the random states (torch, CUDA, numpy,
  Python, the data module's augmentation generator) so that a resumed run continues exactly as
  the uninterrupted one would have.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.fabric.plugins import TorchCheckpointIO

from prediflow.modelfile import replace_atomically

LAST = "last.ckpt"


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Delete the temp files of :func:`replace_atomically` whose writing process is gone.

    A ``kill -9`` in the middle of a write leaves ``.<name>.<pid>.tmp`` beside the target (the
    target itself is intact). Files of live processes (a concurrent writer) are kept.

    Returns:
        The files removed.
    """
    removed = []
    for tmp in Path(folder).glob(".*.tmp"):
        pid = tmp.name.rsplit(".", 2)[-2]
        if pid.isdigit() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class SafeCheckpointIO(TorchCheckpointIO):
    """Atomic same-directory writes; ``weights_only=True`` reads with clear errors."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError("SafeCheckpointIO takes no storage_options")
        replace_atomically(lambda tmp: torch.save(checkpoint, tmp), path)

    def load_checkpoint(
        self, path: Any, map_location: Any = None, weights_only: bool | None = None
    ) -> dict[str, Any]:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"checkpoint {path} does not exist (ckpt_path=...)")
        try:
            ckpt = torch.load(path, map_location=map_location or "cpu", weights_only=True)
        except Exception as err:
            raise ValueError(f"checkpoint {path} is corrupt or not a checkpoint: {err}") from err
        if not isinstance(ckpt, dict) or "pytorch-lightning_version" not in ckpt:
            if isinstance(ckpt, dict) and str(ckpt.get("format", "")).startswith("prediflow/"):
                raise ValueError(
                    f"{path} is a prediflow model file (for evaluate.py or "
                    "PrediFlow.from_checkpoint), not a training checkpoint: resume training "
                    "with ckpt_path=<run>/checkpoints/last.ckpt"
                )
            raise ValueError(f"{path} is not a Lightning training checkpoint (ckpt_path=...)")
        return ckpt


def rng_state(generator: torch.Generator | None = None) -> dict[str, Any]:
    """Every random state a training step reads, as tensors and ints (``weights_only``-safe)."""
    np_state = np.random.get_state()
    py_state = random.getstate()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": {
            "version": int(py_state[0]),
            "state": torch.tensor(py_state[1], dtype=torch.int64),
            "gauss": py_state[2],
        },
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    if generator is not None:
        state["data"] = generator.get_state()
    return state


def set_rng_state(state: dict[str, Any], generator: torch.Generator | None = None) -> None:
    """Restore what :func:`rng_state` captured."""
    torch.set_rng_state(state["torch"])
    npy = state["numpy"]
    np.random.set_state(
        (
            "MT19937",
            npy["keys"].numpy().astype(np.uint32),
            int(npy["pos"]),
            int(npy["has_gauss"]),
            float(npy["cached_gaussian"]),
        )
    )
    py = state["python"]
    random.setstate((int(py["version"]), tuple(int(v) for v in py["state"]), py["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    if generator is not None and "data" in state:
        generator.set_state(state["data"])


def data_generator(trainer: L.Trainer) -> torch.Generator | None:
    """The data module's augmentation generator, if it has one."""
    dm = getattr(trainer, "datamodule", None)
    gen = getattr(dm, "generator", None)
    return gen if isinstance(gen, torch.Generator) else None


class EpochCheckpoint(L.Callback):
    """Write ``<dirpath>/last.ckpt`` at every training epoch end, random states included.

    The states are restored at ``on_train_start``, after the sanity-check validation (which
    draws random numbers too), so the first resumed epoch sees exactly the states the
    interrupted run would have had.

    Args:
        dirpath: the run's ``checkpoints/`` folder.
        fingerprint: hash of what the training depends on (:func:`resume_path` refuses to
            resume a checkpoint of another configuration from the same folder).
    """

    def __init__(self, dirpath: str | Path, fingerprint: str = "") -> None:
        self.dirpath = Path(dirpath)
        self.fingerprint = fingerprint
        self._capture: dict[str, Any] | None = None
        self._pending: dict[str, Any] | None = None

    @property
    def path(self) -> Path:
        """``<dirpath>/last.ckpt``."""
        return self.dirpath / LAST

    @property
    def state_key(self) -> str:
        return "EpochCheckpoint"

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self._capture, "fingerprint": self.fingerprint}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._pending = state_dict.get("rng")

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or getattr(trainer, "fast_dev_run", False):
            return
        self._capture = rng_state(data_generator(trainer))
        trainer.save_checkpoint(self.path, weights_only=False)  # the full state, to resume

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._pending is not None:
            set_rng_state(self._pending, data_generator(trainer))
            self._pending = None


def resume_path(dirpath: str | Path, fingerprint: str) -> Path | None:
    """``<dirpath>/last.ckpt`` if an interrupted fit of the same configuration left one.

    Raises:
        ValueError: the folder holds the checkpoint of another configuration (resuming it
            would mix two runs; choose another output folder or delete it).
    """
    path = Path(dirpath) / LAST
    if Path(dirpath).is_dir():
        remove_stale_temps(dirpath)
    if not path.is_file():
        return None
    ckpt = SafeCheckpointIO().load_checkpoint(path)
    stored = (ckpt.get("callbacks") or {}).get("EpochCheckpoint", {}).get("fingerprint")
    if stored != fingerprint:
        raise ValueError(
            f"{path} was written by a run of another configuration (fingerprint {stored!r}, "
            f"this run {fingerprint!r}): use another output folder (hydra.run.dir=...), "
            "resume=false to train from scratch, or delete it"
        )
    return path
