"""The DCT (prediflow.ops.dct) and last-frame padding (prediflow.ops.padding)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import torch

from prediflow.ops.dct import dct_matrix, from_dct, to_dct
from prediflow.ops.padding import pad_last_frame


# ---------------------------------------------------------------------------------- DCT
def test_dct_orthonormal_and_matches_scipy() -> None:
    D = dct_matrix(150, dtype=torch.float64)
    assert torch.allclose(D @ D.T, torch.eye(150, dtype=torch.float64), atol=1e-12)
    x = np.random.default_rng(0).normal(size=(150, 7))
    ours = to_dct(torch.from_numpy(x), 150).numpy()
    assert np.allclose(ours, scipy.fft.dct(x, type=2, norm="ortho", axis=0), atol=1e-10)


def test_dct_round_trip_and_low_pass() -> None:
    x = torch.randn(2, 150, 5, dtype=torch.float64)
    assert torch.allclose(from_dct(to_dct(x), 150), x, atol=1e-10)
    # A signal made of the first 20 cosines is reproduced exactly by 20 coefficients ...
    coeffs = torch.zeros(150, 3, dtype=torch.float64)
    coeffs[:20] = torch.randn(20, 3, dtype=torch.float64)
    smooth = from_dct(coeffs, 150)
    assert torch.allclose(from_dct(to_dct(smooth, 20), 150), smooth, atol=1e-10)
    # ... while a component at coefficient 40 is removed entirely (low-pass).
    high = dct_matrix(150, dtype=torch.float64)[40][:, None]  # (150, 1)
    assert torch.allclose(to_dct(high, 20), torch.zeros(20, 1, dtype=torch.float64), atol=1e-12)


def test_dct_bad_args() -> None:
    with pytest.raises(ValueError, match="n_dct"):
        dct_matrix(10, 11)
    with pytest.raises(ValueError, match=r"\(\.\.\., T, D\)"):
        to_dct(torch.zeros(5))


def test_pad_last_frame_repeats_and_does_not_modify() -> None:
    obs = torch.arange(12.0).reshape(1, 4, 3)
    before = obs.clone()
    out = pad_last_frame(obs, 7)
    assert out.shape == (1, 7, 3)
    assert torch.equal(out[:, :4], obs) and torch.equal(out[0, 4:], obs[0, 3].expand(3, 3))
    assert torch.equal(obs, before)
    with pytest.raises(ValueError):
        pad_last_frame(obs, 3)
