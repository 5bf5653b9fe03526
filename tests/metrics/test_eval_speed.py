"""The faster evaluation kernels give the numbers of the old ones (#20 item 8); the evaluation
batch size and the residual spread's window count are parameters."""

from __future__ import annotations

import pytest
import torch

import prediflow.evaluation as evaluation
from prediflow.metrics.accumulator import MotionMetrics
from prediflow.metrics.calibration import energy_score
from prediflow.metrics.displacement import all_finite, per_window_metrics
from prediflow.metrics.diversity import apd
from tests.helpers import tiny_model


def old_apd(pred: torch.Tensor) -> torch.Tensor:
    """The APD kernel before #20: cdist's direct form over the full (S, S) matrix."""
    B, S = pred.shape[:2]
    if S < 2:
        return pred.new_zeros(B)
    flat = pred.reshape(B, S, -1)
    dist = torch.cdist(flat, flat, compute_mode="donot_use_mm_for_euclid_dist")
    iu = torch.triu_indices(S, S, offset=1)
    return dist[:, iu[0], iu[1]].mean(dim=-1)


def motion_like(B: int, S: int, Tp: int = 30, J: int = 6, seed: int = 0) -> torch.Tensor:
    """Poses about 1 m from the origin, samples a few cm to dm apart (as predictions are)."""
    g = torch.Generator().manual_seed(seed)
    base = 1.0 + 0.3 * torch.randn(B, 1, 1, J, 3, generator=g)
    return base + 0.1 * torch.randn(B, S, Tp, J, 3, generator=g).cumsum(dim=2) / Tp**0.5


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.float16, torch.bfloat16])
def test_all_finite_is_isfinite_all(dtype: torch.dtype) -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 5, 6, generator=g).to(dtype)
    assert all_finite(x) and all_finite(x[:0]) and all_finite(torch.tensor(1.0, dtype=dtype))
    for bad in (float("nan"), float("inf"), -float("inf")):
        for where in ((0, 0, 0), (3, 4, 5), (2, 1, 3)):
            y = x.clone()
            y[where] = bad
            assert all_finite(y) == bool(torch.isfinite(y).all()) is False
    both = x.clone()
    both[0, 0, 0], both[1, 1, 1] = float("inf"), float("nan")
    assert not all_finite(both)


@pytest.mark.parametrize("S", [1, 2, 7, 50])
def test_apd_equals_the_old_kernel(S: int) -> None:
    pred = motion_like(3, S, seed=S)
    new, old = apd(pred), old_apd(pred)
    torch.testing.assert_close(new, old, rtol=1e-6, atol=1e-7)
    # Both are float32 roundings of the float64 value, within a few ulps of it.
    exact = old_apd(pred.double())
    eps = torch.finfo(torch.float32).eps
    assert ((new.double() - exact).abs() <= 4 * eps * exact).all()
    assert apd(pred.double()).dtype == torch.float64
    assert apd(pred[:0]).shape == (0,)


def test_apd_still_refuses_bad_input() -> None:
    pred = motion_like(2, 4)
    pred[1, 2, 3, 4, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN or inf"):
        apd(pred)
    with pytest.raises(ValueError, match="NaN or inf"):
        per_window_metrics(pred, pred[:, 0])


def test_motion_metrics_apd_and_energy_equal_the_old_kernels() -> None:
    pred, gt = motion_like(5, 20, seed=1), motion_like(5, 1, seed=2)[:, 0]
    meter = MotionMetrics(fps=10.0, horizons_s=(1.0, 3.0))
    meter.update(pred, gt)
    out = meter.compute()
    old = old_apd(pred)
    torch.testing.assert_close(out["apd"], old.double().mean(), rtol=1e-6, atol=0)
    es_old = energy_score(pred, gt, pair_mean=old).double().mean()
    torch.testing.assert_close(out["energy_score"], es_old, rtol=1e-6, atol=1e-7)


@pytest.fixture(scope="module")
def dm(tmp_path_factory: pytest.TempPathFactory, cache_dir):  # noqa: ANN001, ANN201
    from prediflow.tasks.common import setup_data
    from tests.conftest import compose_cfg, tiny_overrides

    tmp = tmp_path_factory.mktemp("eval_speed")
    return setup_data(compose_cfg("train", tiny_overrides(tmp, cache_dir)))


def test_batch_size_is_a_parameter(dm) -> None:  # noqa: ANN001
    model = tiny_model(dm, "det")
    kw = {"n": 3, "m": 1, "agg": "mean", "robot_links": dm.robot_links, "progress": False}
    a = evaluation.evaluate_split(model, dm, "test", batch_size=8, **kw, shrink_grid=(0.5,))
    b = evaluation.evaluate_split(model, dm, "test", batch_size=5, **kw, shrink_grid=(0.5,))
    assert a.keys() == b.keys() and all(a[k].keys() == b[k].keys() for k in a)
    # The held pose draws no noise: the same numbers whatever the batches.
    for key, value in a["last_frame"].items():
        assert b["last_frame"][key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
    with pytest.raises(ValueError, match="batch_size must be >= 1"):
        evaluation.evaluate_split(model, dm, "test", batch_size=0, **kw)


def test_residual_spread_covers_the_first_spread_windows(dm, monkeypatch) -> None:  # noqa: ANN001
    model = tiny_model(dm, "flow")
    sizes: list[int] = []
    spread_sums = evaluation._spread_sums

    def record(model, y_init, *args):  # noqa: ANN001, ANN202
        sizes.append(y_init.shape[0])
        return spread_sums(model, y_init, *args)

    monkeypatch.setattr(evaluation, "_spread_sums", record)
    kw = {"n": 2, "m": 2, "agg": "mean", "progress": False}
    out = evaluation.evaluate_split(model, dm, "test", batch_size=5, spread_windows=7, **kw)
    assert sizes == [5, 2] and out["model"]["residual_spread"] > 0
    sizes.clear()
    evaluation.evaluate_split(model, dm, "test", batch_size=8, **kw)  # default: 64 windows
    assert sizes == [8, len(dm.eval_dataset("test")) - 8]
