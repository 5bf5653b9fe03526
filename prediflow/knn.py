"""The nearest-neighbour reference: the futures of the K closest training windows as K samples.

For an observed human motion (T_o frames) the K training windows whose observed motion is closest
lend their futures, relative to their own last observed pose, as K samples, each added to the
query's last observed pose. It draws what followed similar observations, so it shows how far the
learned predictors are from what the data allows.

Features of a window (:func:`window_features`, human only: the predictors do not see the robot
either): the observed poses relative to the last observed pose at every ``every``-th frame
(frames 0, every, 2·every, ...), then the last observed pose itself, all flattened. Features are
standardised with the mean and (population) standard deviation of the training windows only;
distances are Euclidean in the standardised space.

The fitted :class:`KNNReference` keeps the training frames once (concatenated trials) and the
start frame of each training window, so futures are gathered on demand instead of storing
W · T_p · J · 3 floats (about 0.9 GB for hrc_sim at stride 15). Distances are computed in chunks
of query windows, bounded by :data:`MAX_DISTANCE_ELEMENTS` entries per chunk.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from prediflow.data.trial import Trial
from prediflow.data.windows import fixed_windows

#: Stride (frames) of the training windows of the reference (0.25 s at 60 Hz).
DEFAULT_STRIDE = 15
#: Every how many observed frames a pose enters the features.
DEFAULT_EVERY = 3
#: Added to the feature standard deviation (constant features would divide by zero).
STD_EPS = 1e-6
#: Bound on the entries of one (queries, training windows) distance block.
MAX_DISTANCE_ELEMENTS = 1 << 24
#: Training windows whose features are computed at once when fitting.
_FIT_CHUNK = 4096


@dataclass(frozen=True)
class KNNReference:
    """A fitted nearest-neighbour reference (build it with :func:`fit_reference`).

    Attributes:
        mean: (F,) feature mean over the training windows.
        std: (F,) feature standard deviation over the training windows, plus :data:`STD_EPS`.
        features: (W, F) standardised features of the W training windows.
        sq_norms: (W,) squared Euclidean norms of ``features``.
        frames: (N, J, 3) the human frames of every training trial, concatenated.
        starts: (W,) int64 index into ``frames`` of each training window's first frame.
        t_obs: T_o observed frames per window.
        t_pred: T_p predicted frames per window.
        every: every how many observed frames a pose enters the features.
        stride: stride (frames) of the training windows.
    """

    mean: Tensor
    std: Tensor
    features: Tensor
    sq_norms: Tensor
    frames: Tensor
    starts: Tensor
    t_obs: int
    t_pred: int
    every: int
    stride: int

    @property
    def n_windows(self) -> int:
        """W, the number of training windows (the largest usable K)."""
        return int(self.features.shape[0])

    @property
    def device(self) -> torch.device:
        """Where the reference's tensors are."""
        return self.features.device


def window_features(observed: Tensor, every: int = DEFAULT_EVERY) -> Tensor:
    """Unstandardised features of observed human motion.

    Args:
        observed: (..., T_o, J, 3) observed poses.
        every: keep the relative poses of frames 0, every, 2·every, ... .

    Returns:
        (..., F) with F = ceil(T_o / every) · 3J + 3J: the kept poses minus the last observed
        pose, then the last observed pose, each flattened over (J, 3).
    """
    if observed.dim() < 3 or observed.shape[-1] != 3:
        raise ValueError(f"observed must have shape (..., T_o, J, 3), got {tuple(observed.shape)}")
    last = observed[..., -1:, :, :]  # (..., 1, J, 3)
    rel = (observed - last)[..., ::every, :, :].flatten(-3)  # (..., ceil(T_o/every) * 3J)
    return torch.cat([rel, last.flatten(-3)], dim=-1)


def training_windows(
    trials: Sequence[Trial], t_obs: int, t_pred: int, stride: int
) -> tuple[Tensor, Tensor]:
    """The concatenated human frames of ``trials`` and the starts of their fixed-stride windows.

    Args:
        trials: the training trials.
        t_obs, t_pred: T_o and T_p; a window spans T_o + T_p frames of one trial.
        stride: frames between consecutive window starts of a trial.

    Returns:
        ``(frames (N, J, 3) float32, starts (W,) int64)``: window w covers
        ``frames[starts[w] : starts[w] + T_o + T_p]``, never straddling two trials.
    """
    idx = fixed_windows(list(trials), t_obs + t_pred, stride)  # (W, 2) [trial, start]
    offsets = np.concatenate([[0], np.cumsum([t.n_frames for t in trials])])[:-1]
    starts = offsets[idx[:, 0]] + idx[:, 1] if len(idx) else np.zeros(0, dtype=np.int64)
    frames = np.concatenate([np.asarray(t.human, dtype=np.float32) for t in trials])
    return torch.from_numpy(frames), torch.from_numpy(starts.astype(np.int64))


def _gather(frames: Tensor, starts: Tensor, offset: int, length: int) -> Tensor:
    """Frames ``starts + offset + [0, length)``: (..., ) starts -> (..., length, J, 3)."""
    steps = torch.arange(offset, offset + length, device=starts.device)
    return frames[starts[..., None] + steps]


def fit_reference(
    trials: Sequence[Trial],
    t_obs: int,
    t_pred: int,
    stride: int = DEFAULT_STRIDE,
    every: int = DEFAULT_EVERY,
) -> KNNReference:
    """Fit the reference on training trials: window features, their standardisation, futures.

    Args:
        trials: the TRAIN trials only (the standardisation is computed from them).
        t_obs, t_pred: T_o and T_p of the evaluation windows.
        stride: frames between the training windows' starts.
        every: observed-frame subsampling of the features.

    Returns:
        The reference on the CPU (move it with :func:`move_reference`).

    Raises:
        ValueError: if no trial holds a window of T_o + T_p frames, or on a bad stride.
    """
    if stride < 1 or every < 1:
        raise ValueError(f"stride ({stride}) and every ({every}) must be >= 1")
    frames, starts = training_windows(trials, t_obs, t_pred, stride)
    if len(starts) == 0:
        raise ValueError(f"no training trial holds a window of {t_obs + t_pred} frames")
    feats = torch.cat(
        [
            window_features(_gather(frames, starts[c : c + _FIT_CHUNK], 0, t_obs), every)
            for c in range(0, len(starts), _FIT_CHUNK)
        ]
    )  # (W, F)
    mean = feats.double().mean(0)
    std = feats.double().std(0, correction=0) + STD_EPS
    feats = ((feats - mean.float()) / std.float()).contiguous()
    return KNNReference(
        mean=mean.float(),
        std=std.float(),
        features=feats,
        sq_norms=feats.pow(2).sum(-1),
        frames=frames,
        starts=starts,
        t_obs=int(t_obs),
        t_pred=int(t_pred),
        every=int(every),
        stride=int(stride),
    )


def reference_from_datamodule(dm: Any, stride: int = DEFAULT_STRIDE) -> KNNReference:
    """:func:`fit_reference` on the TRAIN trials of a set-up :class:`HRCDataModule`."""
    return fit_reference(dm.trials["train"], dm.spec.t_obs, dm.spec.t_pred, stride)


def move_reference(reference: KNNReference, device: torch.device | str) -> KNNReference:
    """The same reference with its tensors on ``device``."""
    moved = {
        f.name: getattr(reference, f.name).to(device)
        for f in dataclasses.fields(reference)
        if isinstance(getattr(reference, f.name), Tensor)
    }
    return dataclasses.replace(reference, **moved)


def _check_query(reference: KNNReference, observed: Tensor, k: int) -> None:
    J = reference.frames.shape[1]
    if observed.dim() != 4 or tuple(observed.shape[1:]) != (reference.t_obs, J, 3):
        raise ValueError(
            f"observed must have shape (B, T_o, J, 3) = (B, {reference.t_obs}, {J}, 3), "
            f"got {tuple(observed.shape)}"
        )
    if not 1 <= k <= reference.n_windows:
        raise ValueError(
            f"k = {k} neighbours asked for, but the reference has {reference.n_windows} "
            f"training windows (stride {reference.stride}); need 1 <= k <= {reference.n_windows}"
        )


def knn_neighbours(reference: KNNReference, observed: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """The K training windows nearest to each observation, nearest first.

    Args:
        reference: the fitted reference.
        observed: (B, T_o, J, 3) observed human motion (on the reference's device).
        k: K neighbours, 1 <= K <= W.

    Returns:
        ``(distances (B, K), indices (B, K) int64)``: standardised-feature Euclidean distances
        (ascending) and the training windows' indices.

    Raises:
        ValueError: on a bad shape or K outside [1, W].
    """
    _check_query(reference, observed, k)
    query = (window_features(observed.float(), reference.every) - reference.mean) / reference.std
    rows = max(1, MAX_DISTANCE_ELEMENTS // reference.n_windows)
    dists, idx = [], []
    for c in range(0, query.shape[0], rows):
        q = query[c : c + rows]  # (b, F)
        # Squared distances up to the query's own norm (constant per row): one matmul.
        d2 = reference.sq_norms - 2.0 * q @ reference.features.T  # (b, W)
        top = d2.topk(k, dim=-1, largest=False, sorted=False).indices  # (b, K)
        # The matmul form loses precision to cancellation: recompute the K distances directly.
        exact = torch.linalg.vector_norm(q[:, None] - reference.features[top], dim=-1)
        order = exact.argsort(dim=-1, stable=True)
        dists.append(exact.gather(-1, order))
        idx.append(top.gather(-1, order))
    return torch.cat(dists), torch.cat(idx)


def neighbour_futures(reference: KNNReference, indices: Tensor, last: Tensor) -> Tensor:
    """The futures of training windows, moved to start from given last observed poses.

    Args:
        reference: the fitted reference.
        indices: (B, K) training-window indices.
        last: (B, J, 3) the last observed pose each window's futures are added to.

    Returns:
        (B, K, T_p, J, 3): ``future_w - last_obs_w + last_b`` for every index w of row b.
    """
    starts = reference.starts[indices]  # (B, K)
    t_obs = reference.t_obs
    own_last = reference.frames[starts + t_obs - 1]  # (B, K, J, 3)
    future = _gather(reference.frames, starts, t_obs, reference.t_pred)  # (B, K, T_p, J, 3)
    return future - own_last[:, :, None] + last[:, None, None].to(future.dtype)


def knn_samples(reference: KNNReference, observed: Tensor, k: int) -> Tensor:
    """K samples per observation: the futures of its K nearest training windows.

    Args:
        reference: the fitted reference.
        observed: (B, T_o, J, 3) observed human motion, absolute coordinates.
        k: K samples (neighbours), 1 <= K <= W.

    Returns:
        (B, K, T_p, J, 3) absolute future poses, nearest neighbour first, on ``observed``'s
        device.

    Raises:
        ValueError: on a bad shape or K outside [1, W].
    """
    obs = observed.to(reference.device)
    _, idx = knn_neighbours(reference, obs, k)
    return neighbour_futures(reference, idx, obs[:, -1]).to(observed.device)
