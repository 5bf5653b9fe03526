"""The nearest-neighbour reference (prediflow/knn.py): hand-checkable properties."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from prediflow.data.trial import Skeleton, Trial
from prediflow.evaluation import evaluate_split
from prediflow.knn import (
    fit_reference,
    knn_neighbours,
    knn_samples,
    move_reference,
    neighbour_futures,
    training_windows,
    window_features,
)
from prediflow.metrics.displacement import frame_distances, per_window_metrics
from prediflow.models.predictors import SwiftDiff
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.pipeline import PrediFlow
from tests.conftest import compose_cfg, tiny_overrides

T_OBS, T_PRED, J = 6, 4, 2


def _trial(human: np.ndarray, split: str, name: str) -> Trial:
    skel = Skeleton("toy", ("root", "tip"), (-1, 0))
    return Trial(human=human, fps=60.0, skeleton=skel, trial_id=name, subject=name, split=split)


def _random_walk(seed: int, n_frames: int) -> np.ndarray:
    """(n_frames, J, 3) a smooth-ish random motion, distinct for every seed."""
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0.0, 0.05, (n_frames, J, 3)), axis=0).astype(np.float32)


def _windows(human: np.ndarray, stride: int) -> torch.Tensor:
    """(W, T_o + T_p, J, 3) every window of one trial at ``stride``."""
    T = T_OBS + T_PRED
    return torch.stack(
        [torch.from_numpy(human[s : s + T]) for s in range(0, len(human) - T + 1, stride)]
    )


@pytest.fixture
def toy() -> list[Trial]:
    return [_trial(_random_walk(s, 40), "train", f"t{s}") for s in range(3)]


def test_window_features_by_hand() -> None:
    obs = torch.arange(T_OBS * J * 3, dtype=torch.float32).reshape(1, T_OBS, J, 3)
    f = window_features(obs, every=3)
    last = obs[0, -1].flatten()
    # Frames 0 and 3 minus the last one (frame 5), then the last pose.
    expected = torch.cat([(obs[0, 0] - obs[0, 5]).flatten(), (obs[0, 3] - obs[0, 5]).flatten()])
    assert f.shape == (1, 2 * J * 3 + J * 3)
    assert torch.equal(f[0], torch.cat([expected, last]))


def test_training_windows_never_straddle_trials(toy: list[Trial]) -> None:
    frames, starts = training_windows(toy, T_OBS, T_PRED, stride=5)
    assert frames.shape == (3 * 40, J, 3)
    # Starts 0, 5, ..., 30 in each 40-frame trial (a window needs 10 frames).
    assert starts.tolist() == [o + s for o in (0, 40, 80) for s in range(0, 31, 5)]


def test_duplicate_windows_return_their_own_future_exactly(toy: list[Trial]) -> None:
    ref = fit_reference(toy, T_OBS, T_PRED, stride=5)
    # Queries: copies of the training windows (observation and future).
    win = torch.cat([_windows(t.human, 5) for t in toy])  # (W, T, J, 3)
    obs, truth = win[:, :T_OBS], win[:, T_OBS:]
    dist, idx = knn_neighbours(ref, obs, k=3)
    assert idx[:, 0].tolist() == list(range(ref.n_windows))  # itself, nearest first
    assert dist[:, 0].max() == 0.0 and bool((dist[:, 1:] > dist[:, :1]).all())
    samples = knn_samples(ref, obs, k=3)
    assert samples.shape == (len(win), 3, T_PRED, J, 3)
    assert torch.allclose(samples[:, 0], truth, atol=1e-6)
    m = per_window_metrics(samples, truth)
    assert m["ade_best"].max() < 1e-6 and m["fde_best"].max() < 1e-6
    assert bool((m["ade_best"] <= m["ade_median"]).all())
    assert bool((m["ade_median"] <= m["ade_worst"]).all())


def test_futures_are_moved_to_the_query_last_pose(toy: list[Trial]) -> None:
    ref = fit_reference(toy, T_OBS, T_PRED, stride=5)
    idx = torch.tensor([[0, 1]])
    shift = torch.tensor([1.0, -2.0, 0.5])
    last = ref.frames[T_OBS - 1] + shift  # window 0's last pose, translated
    fut = neighbour_futures(ref, idx, last[None])
    own = ref.frames[T_OBS : T_OBS + T_PRED]  # window 0 starts at frame 0
    assert torch.allclose(fut[0, 0], own + shift, atol=1e-6)
    # Window 1 (start 5): its own displacement from its last pose, added to ``last``.
    f1 = ref.frames[5 + T_OBS : 5 + T_OBS + T_PRED] - ref.frames[5 + T_OBS - 1]
    assert torch.allclose(fut[0, 1], f1 + last, atol=1e-6)


def test_standardisation_uses_the_training_windows_only(toy: list[Trial]) -> None:
    ref = fit_reference(toy, T_OBS, T_PRED, stride=5)
    win = torch.cat([_windows(t.human, 5) for t in toy])
    raw = window_features(win[:, :T_OBS])
    assert torch.allclose(ref.mean, raw.double().mean(0).float(), atol=1e-5)
    assert torch.allclose(ref.std, raw.double().std(0, correction=0).float() + 1e-6, atol=1e-5)
    assert torch.allclose(ref.features.mean(0), torch.zeros(raw.shape[1]), atol=1e-4)
    # Querying with far-away motion changes nothing of the fitted statistics.
    far = win[:2, :T_OBS] + 100.0
    knn_samples(ref, far, k=2)
    assert torch.allclose(ref.mean, raw.double().mean(0).float(), atol=1e-5)


def test_bad_k_and_shapes_are_clear_errors(toy: list[Trial]) -> None:
    ref = fit_reference(toy, T_OBS, T_PRED, stride=5)
    obs = torch.zeros(2, T_OBS, J, 3)
    with pytest.raises(ValueError, match=rf"k = {ref.n_windows + 1} neighbours.*{ref.n_windows}"):
        knn_samples(ref, obs, k=ref.n_windows + 1)
    with pytest.raises(ValueError, match="k = 0"):
        knn_samples(ref, obs, k=0)
    with pytest.raises(ValueError, match=r"\(B, T_o, J, 3\)"):
        knn_samples(ref, torch.zeros(2, T_OBS + 1, J, 3), k=1)
    with pytest.raises(ValueError, match="no training trial"):
        fit_reference(toy, 30, 120)
    assert knn_samples(ref, obs, k=ref.n_windows).shape == (2, ref.n_windows, T_PRED, J, 3)


def test_chunked_distances_match_one_block(toy: list[Trial], monkeypatch) -> None:
    import prediflow.knn as knn

    ref = fit_reference(toy, T_OBS, T_PRED, stride=1)
    obs = torch.from_numpy(_random_walk(9, 40))[None, :T_OBS].repeat(5, 1, 1, 1)
    obs = obs + torch.linspace(0, 0.2, 5)[:, None, None, None]
    one = knn_neighbours(ref, obs, k=4)
    monkeypatch.setattr(knn, "MAX_DISTANCE_ELEMENTS", 1)  # one query per block
    chunked = knn_neighbours(ref, obs, k=4)
    assert torch.equal(one[1], chunked[1])
    # Distances against a brute-force computation in the standardised space.
    q = (window_features(obs) - ref.mean) / ref.std
    brute = torch.cdist(q.double(), ref.features.double()).sort(-1).values[:, :4]
    assert torch.allclose(one[0].double(), brute, atol=1e-5)
    assert move_reference(ref, "cpu").n_windows == ref.n_windows


def test_mean_of_samples_is_no_worse_than_the_mean_sample(toy: list[Trial]) -> None:
    """Convexity of the norm: per window and frame ||mean_s x_s - y|| <= mean_s ||x_s - y||."""
    ref = fit_reference(toy, T_OBS, T_PRED, stride=3)
    query = torch.from_numpy(_random_walk(7, 30))
    win = _windows(query.numpy(), 2)
    samples = knn_samples(ref, win[:, :T_OBS], k=5)
    truth = win[:, T_OBS:]
    d_mean = frame_distances(samples.mean(1), truth)  # (W, T_p)
    d_each = frame_distances(samples, truth[:, None])  # (W, K, T_p)
    assert bool((d_mean <= d_each.mean(1) + 1e-6).all())
    ade_mean = per_window_metrics(samples.mean(1, keepdim=True), truth)["ade_best"]
    assert bool((ade_mean <= d_each.mean(-1).mean(-1) + 1e-6).all())


def test_evaluate_split_scores_the_knn_reference(tmp_path, cache_dir) -> None:
    from prediflow.tasks.common import setup_data

    cfg = compose_cfg("train", tiny_overrides(tmp_path, cache_dir))
    dm = setup_data(cfg)
    assert bool(cfg.eval.knn) and int(cfg.eval.knn_stride) == 15
    t_obs, t_pred = dm.spec.t_obs, dm.spec.t_pred
    predictor = SwiftDiff(t_obs, t_pred, dm.n_joints, dm.n_dct, 0.1, latent=16, depth=1)
    model = PrediFlow(FrozenPredictor(predictor), None, t_obs, t_pred, dm.n_dct, False)
    ref = fit_reference(dm.trials["train"], t_obs, t_pred, stride=15)
    n = 4
    out = evaluate_split(
        model, dm, "test", n=n, m=1, agg="mean", robot_links=dm.robot_links, knn=ref
    )
    knn, mean = out["knn"], out["knn_mean"]
    for metric in ("ade", "fde", "mmade", "mmfde", "fde_1s"):
        assert knn[f"{metric}_best"] <= knn[f"{metric}_median"] <= knn[f"{metric}_worst"]
        # One sample: best = median = worst.
        assert mean[f"{metric}_best"] == pytest.approx(mean[f"{metric}_worst"])
    # Convexity: the mean's ADE <= the mean ADE over samples <= the worst sample's ADE.
    assert mean["ade_median"] <= knn["ade_worst"] + 1e-9
    assert mean["fde_median"] <= knn["fde_worst"] + 1e-9
    assert mean["apd"] == 0.0 and knn["apd"] > 0.0
    assert any(k.startswith("group/") for k in knn)
    assert "penetration_rate" in knn
    # The reference is a model-free baseline: the same numbers with another predictor.
    other = SwiftDiff(t_obs, t_pred, dm.n_joints, dm.n_dct, 0.1, latent=8, depth=1)
    model2 = PrediFlow(FrozenPredictor(other), None, t_obs, t_pred, dm.n_dct, False)
    again = evaluate_split(model2, dm, "test", n=n, m=1, agg="mean", knn=ref, progress=False)
    assert again["knn"]["ade_median"] == pytest.approx(knn["ade_median"])
    without = evaluate_split(model, dm, "test", n=n, m=1, agg="mean", progress=False)
    assert "knn" not in without and "knn_mean" not in without
