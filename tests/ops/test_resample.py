"""Tests for prediflow.ops.resample (linear-interpolation frame-rate conversion)."""

from __future__ import annotations

import numpy as np
import pytest

from prediflow.ops.resample import n_resampled, resample


def test_integer_downsample_equals_decimation() -> None:
    rng = np.random.default_rng(0)
    for T in (994, 1247, 1102, 2, 3):
        x = rng.normal(size=(T, 5, 3)).astype(np.float32)
        y = resample(x, 120.0, 60.0)
        assert y.dtype == np.float32
        np.testing.assert_array_equal(y, x[::2])
    x = rng.normal(size=(31, 2))
    np.testing.assert_array_equal(resample(x, 90.0, 30.0), x[::3])


def test_upsample_doubles_minus_one_with_midpoints() -> None:
    x = np.random.default_rng(1).normal(size=(10, 4, 3))
    y = resample(x, 30.0, 60.0)
    assert y.shape == (19, 4, 3)
    np.testing.assert_array_equal(y[::2], x)
    np.testing.assert_allclose(y[1::2], 0.5 * (x[:-1] + x[1:]), atol=1e-12)


@pytest.mark.parametrize(
    ("fps_in", "fps_out"), [(30.0, 60.0), (120.0, 50.0), (25.0, 60.0), (60, 7)]
)
def test_linear_signal_reproduced_exactly(fps_in: float, fps_out: float) -> None:
    T = 37
    t_in = np.arange(T) / fps_in
    x = np.stack([2.0 * t_in + 1.0, -3.0 * t_in], axis=-1)  # (T, 2) linear in time
    y = resample(x, fps_in, fps_out)
    n = n_resampled(T, fps_in, fps_out)
    assert y.shape == (n, 2)
    t_out = np.arange(n) / fps_out
    assert t_out[-1] <= t_in[-1] + 1e-12  # never extrapolates past the recording
    assert t_out[-1] + 1 / fps_out > t_in[-1]  # and keeps every sample inside the span
    np.testing.assert_allclose(y, np.stack([2.0 * t_out + 1.0, -3.0 * t_out], -1), atol=1e-12)


def test_shapes_and_identity() -> None:
    x = np.arange(12.0).reshape(4, 3)
    y = resample(x, 60.0, 60.0)
    np.testing.assert_array_equal(y, x)
    assert y is not x
    assert resample(np.arange(5), 1.0, 2.0).dtype == np.float64  # ints become float64
    assert resample(np.zeros((4,)), 30.0, 60.0).shape == (7,)


def test_input_untouched() -> None:
    x = np.random.default_rng(2).normal(size=(8, 3))
    x0 = x.copy()
    resample(x, 30.0, 45.0)
    np.testing.assert_array_equal(x, x0)


@pytest.mark.parametrize(("fps_in", "fps_out"), [(0.0, 60.0), (30.0, -1.0), (float("nan"), 60.0)])
def test_bad_rates(fps_in: float, fps_out: float) -> None:
    with pytest.raises(ValueError, match="fps_"):
        resample(np.zeros((5, 3)), fps_in, fps_out)


def test_too_short() -> None:
    with pytest.raises(ValueError, match="T >= 2"):
        resample(np.zeros((1, 3)), 30.0, 60.0)
    with pytest.raises(ValueError, match="T >= 2"):
        resample(np.float64(1.0), 30.0, 60.0)
