"""Multimodal ground-truth index: agreement with scipy, strict threshold, bounded memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import torch
from scipy.spatial.distance import pdist, squareform

from prediflow.data.multimodal import (
    gather_multimodal_gt,
    multimodal_index,
    multimodal_stats,
    row_chunks,
)


def scipy_index(x: np.ndarray, threshold: float) -> list[np.ndarray]:
    dist = squareform(pdist(x))  # (W, W) float64, the reference implementation
    return [np.flatnonzero(row < threshold) for row in dist]


def assert_same(ours: list[np.ndarray], ref: list[np.ndarray]) -> None:
    assert len(ours) == len(ref)
    for i, (a, b) in enumerate(zip(ours, ref, strict=True)):
        assert a.dtype == np.int64
        np.testing.assert_array_equal(a, b, err_msg=f"window {i}")


def test_matches_scipy_on_random_data() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(scale=0.3, size=(300, 9))
    for chunk in (1, 64, 1000):
        assert_same(multimodal_index(x, 0.5, chunk_size=chunk), scipy_index(x, 0.5))
    # Tensors (any float dtype) are accepted and give the same answer in float64.
    assert_same(multimodal_index(torch.from_numpy(x), 0.5), scipy_index(x, 0.5))


def test_self_is_always_included() -> None:
    x = np.random.default_rng(1).normal(size=(50, 6)) * 100.0  # all far apart
    index = multimodal_index(x, 0.5)
    assert all(np.array_equal(idx, [i]) for i, idx in enumerate(index))


def test_strict_threshold() -> None:
    # Exactly representable pair at distance 0.5: excluded at threshold 0.5, included above.
    x = np.array([[0.0, 0.0], [0.5, 0.0], [0.25, 0.0]])
    index = multimodal_index(x, 0.5)
    assert [i.tolist() for i in index] == [[0, 2], [1, 2], [0, 1, 2]]
    assert multimodal_index(x, 0.5000001)[0].tolist() == [0, 1, 2]
    # A threshold equal to scipy's computed distance of a random pair excludes that pair,
    # even though the fast expansion could round it either way.
    rng = np.random.default_rng(2)
    y = rng.normal(scale=0.2, size=(40, 12))
    dist = squareform(pdist(y))
    for i, j in ((0, 1), (3, 17), (20, 39)):
        thr = float(dist[i, j])
        ours = multimodal_index(y, thr, chunk_size=7)
        assert j not in ours[i] and i not in ours[j]
        assert_same(ours, scipy_index(y, thr))


def test_chunked_memory_is_bounded() -> None:
    W, chunk = 3000, 256
    assert [b - a for a, b in row_chunks(W, chunk)][-1] == W % chunk
    assert max(b - a for a, b in row_chunks(W, chunk)) == chunk
    x = np.random.default_rng(3).normal(scale=0.3, size=(W, 6))
    tracemalloc.start()
    try:
        ours = multimodal_index(x, 0.3, chunk_size=chunk)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    full_matrix = W * W * 8  # 72 MB for the scipy squareform; chunked peak is ~9 MB
    assert peak < full_matrix / 6, f"peak {peak / 1e6:.1f} MB"
    assert_same(ours, scipy_index(x, 0.3))


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match=r"\(W, 3J\)"):
        multimodal_index(np.zeros((2, 3, 4)), 0.5)
    with pytest.raises(ValueError, match="threshold"):
        multimodal_index(np.zeros((2, 3)), 0.0)
    with pytest.raises(ValueError, match="NaN"):
        multimodal_index(np.array([[0.0, np.nan]]), 0.5)


def test_stats_excludes_self() -> None:
    index = [np.array([0]), np.array([1, 2]), np.array([1, 2]), np.arange(3, 14)]
    index += [np.arange(3, 14)] * 10  # 14 windows; 11 share one future set (10 others each)
    stats = multimodal_stats(index, min_similar=10)
    assert stats["n_windows"] == 14
    assert stats["share_unique_future"] == pytest.approx(1 / 14)
    # windows 0, 1, 2 have 0, 1, 1 similar (< 10); the other 11 have exactly 10 (not < 10).
    assert stats["share_few_similar"] == pytest.approx(3 / 14)


def test_gather_multimodal_gt() -> None:
    futures = torch.arange(4 * 2 * 1 * 3, dtype=torch.float32).reshape(4, 2, 1, 3)
    index = [np.array([0, 2]), np.array([1]), np.array([0, 2]), np.array([3])]
    mm = gather_multimodal_gt(index, futures, window_ids=[2, 1])
    assert len(mm) == 2 and mm[0].shape == (2, 2, 1, 3) and mm[1].shape == (1, 2, 1, 3)
    torch.testing.assert_close(mm[0], futures[[0, 2]])
    assert len(gather_multimodal_gt(index, futures)) == 4
    with pytest.raises(ValueError, match=r"\(W, T_p, J, 3\)"):
        gather_multimodal_gt(index, futures[:3])
