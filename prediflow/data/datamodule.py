"""``HRCDataModule``: windows of human (and robot) motion split by trial.

Train windows are drawn at random positions each epoch (``samples_per_epoch`` of them, uniform over
all valid starts of all training trials, reproducible from ``(seed, epoch)``); val/test windows sit
at a fixed stride, and so do the windows of ``ood`` (out-of-distribution trials, when a reader
marks some: evaluated, never trained on); the ``all`` split serves every trial's fixed-stride
windows, whatever its split (for evaluating a model on another folder). A window never straddles
two trials. Augmentation (rotation about the robot base's vertical axis and x/y mirroring, human
and robot together) is applied to training batches only. The multimodal ground truths of val/test
are computed once and cached next to the trials (checksummed, written atomically under a lock,
rebuilt with a WARNING if damaged).

The trials are loaded (or generated) at most once per module, whichever of ``prepare_data``,
``setup`` and :meth:`HRCDataModule.signature` comes first.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from prediflow.data.cachefs import atomic_file, cache_lock
from prediflow.data.catalog import load_source, source_key
from prediflow.data.events import window_group
from prediflow.data.multimodal import multimodal_index
from prediflow.data.trial import SPLITS, Trial, missing_split_message, trials_digest
from prediflow.data.windows import WindowSpec, evenly_kept, fixed_windows, random_windows
from prediflow.ops.transforms import augment

log = logging.getLogger(__name__)

#: Splits served as fixed-stride evaluation windows; ``all`` holds every trial, whatever its split.
EVAL_SPLITS = ("val", "test", "ood", "all")


def _mm_digest(flat: np.ndarray, offsets: np.ndarray) -> str:
    """sha256 of a flattened multimodal index (stored inside its cache file)."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(flat, dtype=np.int64).data)
    digest.update(np.ascontiguousarray(offsets, dtype=np.int64).data)
    return digest.hexdigest()


def write_mm_cache(path: Path, index: list[np.ndarray]) -> None:
    """Write a multimodal index atomically as ``flat``, ``offsets`` and their ``sha256``."""
    flat = np.concatenate(index).astype(np.int64) if index else np.zeros(0, np.int64)
    offsets = np.cumsum([0] + [len(ix) for ix in index]).astype(np.int64)
    with atomic_file(path) as f:
        np.savez(f, flat=flat, offsets=offsets, sha256=np.array(_mm_digest(flat, offsets)))


def read_mm_cache(path: Path, n_windows: int) -> tuple[list[np.ndarray] | None, str | None]:
    """Read and verify a multimodal index cache of ``n_windows`` windows.

    Returns:
        ``(index, None)`` for a valid file, ``(None, None)`` when there is none, and
        ``(None, problem)`` when it is damaged (truncated, not an npz, checksum mismatch,
        inconsistent offsets).
    """
    if not path.is_file():
        return None, None
    try:
        with np.load(path, allow_pickle=False) as z:
            flat, offsets, digest = z["flat"], z["offsets"], str(z["sha256"])
    except Exception as err:  # whatever makes it unreadable, it is a damaged cache
        return None, f"unreadable ({type(err).__name__}: {err})"
    if digest != _mm_digest(flat, offsets):
        return None, "sha256 mismatch (corrupt)"
    if (
        offsets.shape != (n_windows + 1,)
        or offsets[0] != 0
        or offsets[-1] != len(flat)
        or np.any(np.diff(offsets) < 0)
        or (len(flat) and (flat.min() < 0 or flat.max() >= n_windows))
    ):
        return None, f"offsets/indices do not fit {n_windows} windows"
    return [flat[offsets[i] : offsets[i + 1]] for i in range(n_windows)], None


def loader_generator(seed: int, epoch: int) -> torch.Generator:
    """A DataLoader's own generator: starting an iterator draws its (worker) base seed from it.

    Without one, every iterator draws from the global generator, so *when* Lightning creates
    the iterators (differently in a resumed fit) would shift every later random number.
    """
    return torch.Generator().manual_seed(hash_seed(seed, epoch))


def hash_seed(*parts: int) -> int:
    """A 63-bit seed from integers (stable across processes, unlike ``hash``)."""
    digest = hashlib.sha256(json.dumps(list(parts)).encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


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
        max_eval_windows: evaluate on an evenly spaced subset of at most this many windows of
            each evaluation split (``None``: all of them).
        seed: seed of the random training windows and the augmentation.
        required_splits: the splits that must have trials (and, for :data:`EVAL_SPLITS`, one
            full window); ``setup`` raises otherwise. Training needs the default; an
            evaluation passes the splits it scores (``["all"]``: any folder with one window).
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
        required_splits: Sequence[str] = ("train", "val", "test"),
        **_: Any,
    ) -> None:
        super().__init__()
        unknown = sorted(set(required_splits) - {"train", *EVAL_SPLITS})
        if unknown:
            raise ValueError(
                f"required_splits: unknown split(s) {unknown}; known: {['train', *EVAL_SPLITS]}"
            )
        self.required_splits = tuple(required_splits)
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
        self._all_trials: list[Trial] | None = None
        self._content_digest: str | None = None
        self.eval_windows: dict[str, np.ndarray] = {}
        self._mm: dict[str, list[np.ndarray]] = {}
        self._generator = torch.Generator().manual_seed(self.seed)
        # Fixed once: the data a module serves (and the signature stored in checkpoints) cannot
        # change under a running job, even if the simulator's code is edited meanwhile.
        self.source_key = source_key(source)

    # ----------------------------------------------------------------------------- set-up
    @property
    def generator(self) -> torch.Generator:
        """The augmentation generator (its state travels in every ``last.ckpt``)."""
        return self._generator

    def reseed(self) -> None:
        """Reset the augmentation generator to the module's seed."""
        self._generator.manual_seed(self.seed)

    def load_trials(self) -> list[Trial]:
        """All trials of the dataset, loaded (or generated) on the first call only."""
        if self._all_trials is None:
            self._all_trials = load_source(self.source, self.cache_dir, self.name, self.source_key)
        return self._all_trials

    def prepare_data(self) -> None:
        """Build (or read) the trial cache once (Lightning calls this at every ``fit``)."""
        self.load_trials()

    def setup(self, stage: str | None = None) -> None:
        """Load trials, check them against the config and index the windows."""
        if self.trials:
            return
        trials = self.load_trials()
        self._check(trials)
        for split in SPLITS:
            self.trials[split] = [t for t in trials if t.split == split]
        for split in self.required_splits:
            if not self.split_trials(split):
                raise ValueError(missing_split_message(self.name, split))
        for split in EVAL_SPLITS:
            win = fixed_windows(self.split_trials(split), self.spec.total, self.stride)
            if len(win) == 0:
                if split not in self.required_splits:
                    continue  # not asked for: served only when it has windows
                raise ValueError(
                    f"dataset {self.name!r}: no {split} trial is {self.spec.total} frames long"
                )
            self.eval_windows[split] = evenly_kept(win, self.max_eval_windows)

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
    def split_trials(self, split: str) -> list[Trial]:
        """The trials of ``split`` (after ``setup``); ``all``: every trial, in source order."""
        return self.load_trials() if split == "all" else self.trials[split]

    @property
    def _reference_trials(self) -> list[Trial]:
        """The trials the layout properties read: train, or all of them for an evaluation."""
        return self.trials["train"] or self.split_trials("all")

    @property
    def has_robot(self) -> bool:
        """Whether every trial carries a robot/partner keypoint stream."""
        return all(t.robot is not None for t in self._reference_trials)

    @property
    def robot_links(self) -> list[tuple[int, int]] | None:
        """Robot link segments as keypoint index pairs (``None``: unknown or no robot)."""
        if self._robot_links is None or not self.has_robot:
            return None
        K = self._reference_trials[0].robot.shape[1]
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
        return self._reference_trials[0].skeleton.n_joints

    @property
    def event_names(self) -> tuple[str, ...] | None:
        """Event vocabulary, if the trials are labelled."""
        return self._reference_trials[0].event_names

    @property
    def content_digest(self) -> str:
        """sha256 of the trials' content (:func:`~prediflow.data.trial.trials_digest`)."""
        if self._content_digest is None:
            self._content_digest = trials_digest(self.load_trials())
        return self._content_digest

    def signature(self) -> str:
        """Hash identifying the data and window protocol (stored in checkpoints).

        Combines the cache key (cache version, source version and config), the digest of the
        generated trials, the frame rate and the window lengths: the same data give the same
        signature in any process; different trials (even from one config) a different one.
        """
        blob = json.dumps(
            {
                "source": self.source_key,
                "content": self.content_digest,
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
        """The fixed-stride windows of ``val``, ``test``, ``ood`` or ``all`` (every trial)."""
        if split not in self.eval_windows:
            raise ValueError(
                f"{missing_split_message(self.name, split, 'windows')}; it serves "
                f"{sorted(self.eval_windows)}"
            )
        return WindowDataset(self.split_trials(split), self.eval_windows[split], self.spec.total)

    def train_dataloader(self) -> DataLoader:
        epoch = self.trainer.current_epoch if self.trainer is not None else 0
        return DataLoader(
            self.train_dataset(epoch),
            batch_size=self.batch_size,
            shuffle=False,  # windows are already drawn at random
            num_workers=self.num_workers,
            drop_last=True,
            generator=loader_generator(self.seed, epoch),
        )

    def _eval_loader(self, split: str) -> DataLoader:
        return DataLoader(
            self.eval_dataset(split),
            batch_size=self.eval_batch_size,
            num_workers=self.num_workers,
            generator=loader_generator(self.seed, -1),
        )

    def val_dataloader(self) -> DataLoader:
        return self._eval_loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._eval_loader("test")

    def augment_batch(self, batch: dict) -> dict:
        """A training batch as the training sees it: human and robot under the same transform.

        Draws from the module's augmentation generator; unchanged without ``augment``.
        """
        if not self.augment_p:
            return batch
        human, robot = augment(
            batch["human"], batch.get("robot"), generator=self._generator, **self.augment_p
        )
        batch = dict(batch, human=human)
        if robot is not None:
            batch["robot"] = robot
        return batch

    def on_after_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        """Augment training batches (:meth:`augment_batch`); val/test batches stay as they are."""
        trainer = self.trainer
        if trainer is None or not trainer.training:
            return batch
        return self.augment_batch(batch)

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

        def compute() -> list[np.ndarray]:
            last = np.stack(
                [ds.trials[int(ti)].human[int(s) + t_last].reshape(-1) for ti, s in ds.windows]
            )  # (W, 3J)
            return multimodal_index(last, self.mm_threshold)

        index = None if path is None else read_mm_cache(path, len(ds))[0]
        if index is None and path is None:
            index = compute()
        elif index is None:
            with cache_lock(path):
                index, problem = read_mm_cache(path, len(ds))  # another process may have won
                if index is None:
                    if problem is not None:
                        log.warning(
                            "multimodal-index cache %s is damaged (%s): rebuilding it",
                            path,
                            problem,
                        )
                        path.unlink(missing_ok=True)
                    index = compute()
                    write_mm_cache(path, index)
        self._mm[split] = index
        return index

    def groups(self, split: str) -> list[str] | None:
        """Per window of ``split`` its event group, from its predicted frames only.

        :func:`~prediflow.data.events.window_group`: the most interactive event covering at
        least 15 predicted frames, else (labels it does not rank, e.g. the handover phases)
        the label of most predicted frames.
        """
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
