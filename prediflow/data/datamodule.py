"""``HRCDataModule``: windows of human (and robot) motion split by trial.

Train windows are drawn at random positions each epoch (``samples_per_epoch`` of them, uniform over
all valid starts of all training trials, reproducible from ``(seed, epoch)``); val/test windows sit
at a fixed stride. A window never straddles two trials. Augmentation (rotation about the robot
base's vertical axis and x/y mirroring, human and robot together) is applied to training batches
only. The multimodal ground truths of val/test are computed once and cached next to the trials.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from prediflow.data.catalog import load_source, source_key
from prediflow.data.events import window_group
from prediflow.data.multimodal import multimodal_index
from prediflow.data.trial import Trial
from prediflow.data.windows import WindowSpec, fixed_windows, random_windows
from prediflow.ops.transforms import augment

log = logging.getLogger(__name__)


class WindowDataset(Dataset):
    """Windows ``[trial_index, start]`` over a list of trials, as dict items.

    Item keys: ``human (T, J, 3)``, ``robot (T, K, 3)`` (when the trials have one), ``events (T,)``
    (when labelled), ``trial``, ``start`` and ``index`` (position in this dataset).
    """

    def __init__(self, trials: list[Trial], windows: np.ndarray, length: int) -> None:
        self.trials = trials
        self.windows = windows
        self.length = length
        self.with_robot = all(t.robot is not None for t in trials)
        self.with_events = all(t.events is not None for t in trials)

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> dict[str, Any]:
        ti, start = (int(v) for v in self.windows[i])
        trial = self.trials[ti]
        sl = slice(start, start + self.length)
        item: dict[str, Any] = {
            "human": torch.from_numpy(trial.human[sl]),
            "trial": ti,
            "start": start,
            "index": i,
        }
        if self.with_robot:
            item["robot"] = torch.from_numpy(trial.robot[sl])
        if self.with_events:
            item["events"] = torch.from_numpy(trial.events[sl])
        return item


class HRCDataModule(L.LightningDataModule):
    """Serve HRC windows for training, validation and testing.

    Args:
        name: dataset name (cache folder prefix).
        source: mapping with ``_target_`` returning ``list[Trial]`` (see ``conf/data``).
        cache_dir: where trials and multimodal indices are cached (``None``: no cache).
        fps: frame rate the trials must have (readers resample to it).
        obs_seconds / pred_seconds: window lengths (paper: 0.5 s / 2 s).
        n_dct: L, DCT coefficients kept (paper: 20).
        n_joints / n_keypoints: J and K the config promises (checked against the trials;
            ``n_keypoints`` null for data without a robot stream).
        robot_links: keypoint index pairs forming the robot's link segments (penetration metric),
            ``"chain"`` for consecutive keypoints, or ``None``.
        stride_seconds: stride of the fixed val/test windows.
        samples_per_epoch: random training windows per epoch (paper: 50,000).
        batch_size / eval_batch_size / num_workers: loader settings.
        mm_threshold: multimodal-GT radius on the last observed pose (paper: 0.2, strict ``<``).
        augment: probabilities ``p_rotate``, ``p_mirror_x``, ``p_mirror_y`` (train only).
        max_eval_windows: evaluate on an evenly spaced subset of at most this many val/test
            windows (``None``: all of them).
        seed: seed of the random training windows and the augmentation.
    """

    def __init__(
        self,
        name: str,
        source: Any,
        cache_dir: str | None,
        fps: float,
        obs_seconds: float = 0.5,
        pred_seconds: float = 2.0,
        n_dct: int = 20,
        n_joints: int | None = None,
        n_keypoints: int | None = None,
        robot_links: str | list[list[int]] | None = None,
        stride_seconds: float = 0.5,
        samples_per_epoch: int = 50_000,
        batch_size: int = 64,
        eval_batch_size: int = 64,
        num_workers: int = 0,
        mm_threshold: float = 0.2,
        augment: dict[str, float] | None = None,
        max_eval_windows: int | None = None,
        seed: int = 0,
        **_: Any,
    ) -> None:
        super().__init__()
        self.name = name
        self.source = source
        self.cache_dir = cache_dir
        self.fps = float(fps)
        self.spec = WindowSpec.from_seconds(obs_seconds, pred_seconds, fps)
        self.n_dct = int(n_dct)
        self.expected_joints = n_joints
        self.expected_keypoints = n_keypoints
        self._robot_links = robot_links
        self.stride = max(int(round(stride_seconds * fps)), 1)
        self.samples_per_epoch = int(samples_per_epoch)
        self.batch_size = int(batch_size)
        self.eval_batch_size = int(eval_batch_size)
        self.num_workers = int(num_workers)
        self.mm_threshold = float(mm_threshold)
        self.augment_p = dict(augment or {})
        self.max_eval_windows = max_eval_windows
        self.seed = int(seed)
        self.trials: dict[str, list[Trial]] = {}
        self.eval_windows: dict[str, np.ndarray] = {}
        self._mm: dict[str, list[np.ndarray]] = {}
        self._generator = torch.Generator().manual_seed(self.seed)
        # Fixed once: the data a module serves (and the signature stored in checkpoints) cannot
        # change under a running job, even if the simulator's code is edited meanwhile.
        self.source_key = source_key(source)

    # ----------------------------------------------------------------------------- set-up
    def prepare_data(self) -> None:
        """Build (or read) the trial cache once (Lightning calls this at every ``fit``)."""
        if not self.trials:
            load_source(self.source, self.cache_dir, self.name, self.source_key)

    def setup(self, stage: str | None = None) -> None:
        """Load trials, check them against the config and index the windows."""
        if self.trials:
            return
        trials = load_source(self.source, self.cache_dir, self.name, self.source_key)
        self._check(trials)
        for split in ("train", "val", "test"):
            self.trials[split] = [t for t in trials if t.split == split]
            if not self.trials[split]:
                raise ValueError(f"dataset {self.name!r} has no {split!r} trials")
        for split in ("val", "test"):
            win = fixed_windows(self.trials[split], self.spec.total, self.stride)
            if len(win) == 0:
                raise ValueError(
                    f"dataset {self.name!r}: no {split} trial is {self.spec.total} frames long"
                )
            if self.max_eval_windows is not None and len(win) > self.max_eval_windows:
                keep = np.linspace(0, len(win) - 1, self.max_eval_windows).round().astype(int)
                win = win[np.unique(keep)]
            self.eval_windows[split] = win

    def _check(self, trials: list[Trial]) -> None:
        first = trials[0]
        for t in trials:
            if abs(t.fps - self.fps) > 1e-6:
                raise ValueError(f"trial {t.trial_id} is at {t.fps} Hz but data.fps={self.fps}")
        J = first.skeleton.n_joints
        if self.expected_joints is not None and self.expected_joints != J:
            raise ValueError(
                f"data.n_joints={self.expected_joints} but the trials have {J} joints"
            )
        has_robot = all(t.robot is not None for t in trials)
        if self.expected_keypoints is not None:
            if not has_robot:
                raise ValueError(
                    f"data.n_keypoints={self.expected_keypoints} but dataset {self.name!r} has no"
                    " robot/partner stream"
                )
            K = first.robot.shape[1]
            if self.expected_keypoints != K:
                raise ValueError(
                    f"data.n_keypoints={self.expected_keypoints} but trials have K={K}"
                )

    # ----------------------------------------------------------------------------- properties
    @property
    def has_robot(self) -> bool:
        """Whether every trial carries a robot/partner keypoint stream."""
        return all(t.robot is not None for t in self.trials["train"])

    @property
    def robot_links(self) -> list[tuple[int, int]] | None:
        """Robot link segments as keypoint index pairs (``None``: unknown or no robot)."""
        if self._robot_links is None or not self.has_robot:
            return None
        K = self.trials["train"][0].robot.shape[1]
        if self._robot_links == "chain":
            return [(k, k + 1) for k in range(K - 1)]
        links = [(int(a), int(b)) for a, b in self._robot_links]
        bad = [p for p in links if not (0 <= p[0] < K and 0 <= p[1] < K)]
        if bad:
            raise ValueError(f"data.robot_links {bad} index keypoints outside [0, {K})")
        return links

    @property
    def n_joints(self) -> int:
        """J of the loaded trials."""
        return self.trials["train"][0].skeleton.n_joints

    @property
    def event_names(self) -> tuple[str, ...] | None:
        """Event vocabulary, if the trials are labelled."""
        return self.trials["train"][0].event_names

    def signature(self) -> str:
        """Hash identifying the data and window protocol (stored in checkpoints)."""
        blob = json.dumps(
            {
                "source": self.source_key,
                "fps": self.fps,
                "t_obs": self.spec.t_obs,
                "t_pred": self.spec.t_pred,
            },
            sort_keys=True,
        )
        return hashlib.sha1(blob.encode()).hexdigest()[:12]

    # ----------------------------------------------------------------------------- loaders
    def train_dataset(self, epoch: int) -> WindowDataset:
        """The random training windows of one epoch (a pure function of seed and epoch)."""
        rng = np.random.default_rng([self.seed, epoch])
        win = random_windows(self.trials["train"], self.spec.total, self.samples_per_epoch, rng)
        return WindowDataset(self.trials["train"], win, self.spec.total)

    def eval_dataset(self, split: str) -> WindowDataset:
        """The fixed-stride windows of ``val`` or ``test``."""
        return WindowDataset(self.trials[split], self.eval_windows[split], self.spec.total)

    def train_dataloader(self) -> DataLoader:
        epoch = self.trainer.current_epoch if self.trainer is not None else 0
        return DataLoader(
            self.train_dataset(epoch),
            batch_size=self.batch_size,
            shuffle=False,  # windows are already drawn at random
            num_workers=self.num_workers,
            drop_last=True,
        )

    def _eval_loader(self, split: str) -> DataLoader:
        return DataLoader(
            self.eval_dataset(split), batch_size=self.eval_batch_size, num_workers=self.num_workers
        )

    def val_dataloader(self) -> DataLoader:
        return self._eval_loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._eval_loader("test")

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        """Augment training batches (human and robot with the same transform)."""
        trainer = self.trainer
        if trainer is None or not trainer.training or not self.augment_p:
            return batch
        human, robot = augment(
            batch["human"], batch.get("robot"), generator=self._generator, **self.augment_p
        )
        batch = dict(batch, human=human)
        if robot is not None:
            batch["robot"] = robot
        return batch

    # ----------------------------------------------------------------------------- evaluation
    def future(self, split: str) -> torch.Tensor:
        """All ground-truth futures of a split, (W, T_p, J, 3)."""
        ds = self.eval_dataset(split)
        t_obs = self.spec.t_obs
        return torch.stack([ds[i]["human"][t_obs:] for i in range(len(ds))])

    def multimodal(self, split: str) -> list[np.ndarray]:
        """Per window of ``split`` the indices of windows with a similar last observed pose."""
        if split in self._mm:
            return self._mm[split]
        ds = self.eval_dataset(split)
        t_last = self.spec.t_obs - 1
        path = None
        if self.cache_dir is not None:
            key = hashlib.sha1(
                json.dumps(
                    [
                        self.signature(),
                        split,
                        self.stride,
                        self.mm_threshold,
                        self.eval_windows[split].tolist(),
                    ]
                ).encode()
            ).hexdigest()[:12]
            path = Path(self.cache_dir) / f"{self.name}-mm-{key}.npz"
        if path is not None and path.is_file():
            with np.load(path, allow_pickle=False) as z:
                flat, offsets = z["flat"], z["offsets"]
            index = [flat[offsets[i] : offsets[i + 1]] for i in range(len(offsets) - 1)]
        else:
            last = np.stack(
                [ds.trials[int(ti)].human[int(s) + t_last].reshape(-1) for ti, s in ds.windows]
            )  # (W, 3J)
            index = multimodal_index(last, self.mm_threshold)
            if path is not None:
                offsets = np.cumsum([0] + [len(ix) for ix in index])
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(".tmp.npz")
                np.savez(tmp, flat=np.concatenate(index).astype(np.int64), offsets=offsets)
                tmp.replace(path)
        self._mm[split] = index
        return index

    def groups(self, split: str) -> list[str] | None:
        """Per window of ``split`` its event group (the most interactive predicted event)."""
        names = self.event_names
        if names is None:
            return None
        ds = self.eval_dataset(split)
        t_obs = self.spec.t_obs
        return [
            window_group(
                ds.trials[int(ti)].events[int(s) + t_obs : int(s) + self.spec.total], names
            )
            for ti, s in ds.windows
        ]
