"""Calibration metrics (energy score, coverage, rank histogram), their accumulation and report."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from prediflow.metrics import MotionMetrics, apd
from prediflow.metrics.calibration import (
    coverage,
    energy_score,
    rank_histogram,
    rank_interval,
)
from prediflow.report import build_tables, group_runs, load_runs, to_markdown
from prediflow.report.breakdowns import rank_tv, table_calibration
from tests.helpers import CFG, bmw, write_run

F64 = torch.float64


def _poses(vectors: list[list[float]]) -> torch.Tensor:
    """S 3-vectors -> (1, S, T_p=1, J=1, 3)."""
    return torch.tensor(vectors, dtype=F64)[None, :, None, None, :]


def test_energy_score_by_hand() -> None:
    pred = _poses([[0, 0, 0], [3, 0, 0]])
    gt = torch.tensor([0.0, 4.0, 0.0], dtype=F64).view(1, 1, 1, 3)
    # ||x1 - y|| = 4, ||x2 - y|| = 5, ||x1 - x2|| = 3: ES = (4 + 5) / 2 - 3 / 2 = 3.
    torch.testing.assert_close(energy_score(pred, gt), torch.tensor([3.0], dtype=F64))
    torch.testing.assert_close(
        energy_score(pred, gt, pair_mean=apd(pred)), torch.tensor([3.0], dtype=F64)
    )
    # One sample: the flattened-trajectory error. Two frames x two joints flatten together.
    one = torch.zeros(1, 1, 2, 2, 3, dtype=F64)
    truth = torch.zeros(1, 2, 2, 3, dtype=F64)
    truth[0, 0, 0, 0], truth[0, 1, 1, 2] = 3.0, 4.0
    torch.testing.assert_close(energy_score(one, truth), torch.tensor([5.0], dtype=F64))
    with pytest.raises(ValueError, match="pair_mean"):
        energy_score(pred, gt, pair_mean=torch.zeros(2, dtype=F64))


def test_rank_interval_coverage_and_histogram_by_hand() -> None:
    # Samples (3,0,0), (-3,0,0), (0,1,0), truth (0,-1,0): the pooled centre is the origin,
    # distances 3, 3, 1 and the truth's 1. No sample is closer, one ties: PIT ~ U[0, 2/4].
    pred = _poses([[3, 0, 0], [-3, 0, 0], [0, 1, 0]])
    gt = torch.tensor([0.0, -1.0, 0.0], dtype=F64).view(1, 1, 1, 3)
    lo, hi = rank_interval(pred, gt, [0])
    torch.testing.assert_close(lo, torch.tensor([[0.0]], dtype=F64))
    torch.testing.assert_close(hi, torch.tensor([[0.5]], dtype=F64))
    torch.testing.assert_close(coverage(lo, hi, 0.5), torch.tensor([[1.0]], dtype=F64))
    torch.testing.assert_close(coverage(lo, hi, 0.25), torch.tensor([[0.5]], dtype=F64))
    hist = rank_histogram(lo, hi, 4)
    torch.testing.assert_close(hist, torch.tensor([[[0.5, 0.5, 0.0, 0.0]]], dtype=F64))
    # The truth far outside: every sample is closer to the centre, PIT ~ U[3/4, 1].
    far = torch.tensor([0.0, -20.0, 0.0], dtype=F64).view(1, 1, 1, 3)
    lo, hi = rank_interval(pred, far, [0])
    assert (lo.item(), hi.item()) == (0.75, 1.0)
    assert coverage(lo, hi).item() == 0.0
    with pytest.raises(ValueError, match="frames"):
        rank_interval(pred, gt, [1])
    with pytest.raises(ValueError, match="n_bins"):
        rank_histogram(lo, hi, 1)
    with pytest.raises(ValueError, match="level"):
        coverage(lo, hi, 1.0)


def _ensemble(B: int, S: int, spread: float, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Truth and samples from N(m_b, I) per window (m_b random); samples scaled by ``spread``."""
    g = torch.Generator().manual_seed(seed)
    centre = 3.0 * torch.randn(B, 1, 2, 3, 3, generator=g, dtype=F64)  # (B, 1, T_p, J, 3)
    pred = centre + spread * torch.randn(B, S, 2, 3, 3, generator=g, dtype=F64)
    gt = centre[:, 0] + torch.randn(B, 2, 3, 3, generator=g, dtype=F64)
    return pred, gt


def _calibration(spread: float, S: int = 19) -> tuple[torch.Tensor, float, float]:
    pred, gt = _ensemble(4000, S, spread)
    lo, hi = rank_interval(pred, gt, [0, 1])
    hist = rank_histogram(lo, hi, 10).mean(dim=(0, 1))  # (10,)
    return hist, coverage(lo, hi).mean().item(), energy_score(pred, gt).mean().item()


@pytest.mark.parametrize("S", [19, 20, 2])
def test_calibrated_samples_give_a_flat_histogram(S: int) -> None:
    hist, cov, _ = _calibration(1.0, S)
    torch.testing.assert_close(hist.sum(), torch.tensor(1.0, dtype=F64))
    assert (hist - 0.1).abs().max() < 0.02, hist
    assert abs(cov - 0.5) < 0.02


def test_miscalibrated_samples_tilt_the_histogram_and_cost_energy_score() -> None:
    flat, _, es_ok = _calibration(1.0)
    narrow, cov_narrow, es_narrow = _calibration(0.5)
    wide, cov_wide, es_wide = _calibration(2.0)
    # Under-dispersed: the truth lies outside the samples, ranks pile up at the top.
    assert narrow[-1] > 0.4 and narrow[:5].sum() < 0.1 and cov_narrow < 0.15
    # Over-dispersed: the truth is more central than the samples, ranks pile up at the bottom.
    assert wide[0] > 0.4 and wide[5:].sum() < 0.1 and cov_wide > 0.85
    # The energy score is proper: the calibrated set scores best.
    assert es_ok < es_narrow and es_ok < es_wide
    assert rank_tv(flat.tolist()) < 0.05 < rank_tv(narrow.tolist())


def test_motion_metrics_accumulate_calibration() -> None:
    pred, gt = _ensemble(12, 5, 1.0)
    metric = MotionMetrics(fps=1.0, horizons_s=(1.0, 2.0), rank_bins=4)
    metric.update(pred[:5], gt[:5])
    metric.update(pred[5:], gt[5:])
    res = metric.compute()
    torch.testing.assert_close(res["energy_score"], energy_score(pred, gt).mean())
    lo, hi = rank_interval(pred, gt, [0, 1])
    cov = coverage(lo, hi)
    torch.testing.assert_close(res["coverage"], cov.mean())
    torch.testing.assert_close(res["coverage_2s"], cov[:, 1].mean())
    hist = torch.stack([res[f"rank_hist_{j}"] for j in range(4)])
    torch.testing.assert_close(hist, rank_histogram(lo, hi, 4).mean(dim=(0, 1)))
    # One sample per window: an energy score, but no spread to calibrate.
    single = MotionMetrics(fps=1.0, horizons_s=(1.0,))
    single.update(pred[:, :1], gt)
    res1 = single.compute()
    assert "energy_score" in res1 and not any(k.startswith(("coverage", "rank_")) for k in res1)
    with pytest.raises(ValueError, match="coverage_level"):
        MotionMetrics(fps=1.0, coverage_level=0.0)


def test_evaluate_split_scores_calibration_for_model_and_predictor(tmp_path, cache_dir) -> None:
    from prediflow.evaluation import evaluate_split
    from prediflow.models.predictors import SwiftDiff
    from prediflow.models.predictors.base import FrozenPredictor
    from prediflow.models.refiners import MeanFlowRefiner
    from prediflow.pipeline import PrediFlow
    from prediflow.tasks.common import setup_data
    from tests.conftest import compose_cfg, tiny_overrides

    dm = setup_data(compose_cfg("train", tiny_overrides(tmp_path, cache_dir)))
    t_obs, t_pred, L, D = dm.spec.t_obs, dm.spec.t_pred, dm.n_dct, 3 * dm.n_joints
    torch.manual_seed(0)
    predictor = SwiftDiff(t_obs, t_pred, dm.n_joints, L, 0.1, latent=16, depth=1)
    refiner = MeanFlowRefiner(L, D, None, latent=16, depth=1, n_heads=2, ff_dim=16, dropout=0.0)
    refiner.set_alpha(10.0)
    model = PrediFlow(FrozenPredictor(predictor), refiner, t_obs, t_pred, L, False)
    calls = []
    out = evaluate_split(
        model, dm, "test", n=3, m=2, agg="all", progress=False, on_batch=lambda *a: calls.append(a)
    )
    for name in ("model", "predictor"):
        keys = out[name]
        assert keys["energy_score"] > 0 and 0.0 <= keys["coverage"] <= 1.0
        assert {"coverage_0.5s", "coverage_2s", "rank_hist_0", "rank_hist_9"} <= set(keys)
        assert math.isclose(sum(keys[f"rank_hist_{j}"] for j in range(10)), 1.0, rel_tol=1e-9)
    assert "energy_score" in out["sample_mean"] and "coverage" not in out["sample_mean"]
    assert calls and calls[-1][0] == calls[-1][1] == len(dm.eval_dataset("test"))


# ---------------------------------------------------------------------------------- report
def _calib(es: float, cov: float, hist: list[float]) -> dict[str, float]:
    out = {"energy_score": es, "coverage": cov, "coverage_0.5s": cov, "coverage_2s": cov}
    return out | {f"rank_hist_{j}": v for j, v in enumerate(hist)}


FLAT = [0.25] * 4
NARROW = [0.05, 0.05, 0.1, 0.8]


@pytest.fixture
def calib_sweep(tmp_path: Path) -> Path:
    root = tmp_path / "multirun"
    write_run(
        root,
        "flow",
        CFG,
        bmw(((0.2,) * 3,) * 4, **_calib(1.2, 0.2, NARROW)),
        baselines={"predictor": bmw(((0.3,) * 3,) * 4, **_calib(1.5, 0.45, FLAT))},
    )
    write_run(
        root,
        "meanflow",
        {**CFG, "refiner": "meanflow"},
        bmw(((0.19,) * 3,) * 4, **_calib(1.0, 0.5, FLAT)),
        baselines={"predictor": bmw(((0.3,) * 3,) * 4, **_calib(1.5, 0.45, FLAT))},
    )
    write_run(root, "old", {**CFG, "refiner": "det"}, bmw(((0.2,) * 3,) * 4))  # no calibration
    return root


def test_calibration_table(calib_sweep: Path) -> None:
    table = table_calibration(group_runs(load_runs(calib_sweep)))
    labels = [r.label for r in table.rows]
    assert labels[0] == "SwiftDiff (predictor alone)"  # once, though two runs carry it
    assert len(labels) == 3 and not any("Det." in lab for lab in labels)
    headers = [c.header for c in table.columns]
    assert headers == [
        "Energy score (m)",
        "Coverage@50%",
        "Cov.@0.5s",
        "Cov.@2s",
        "Rank hist. TV from flat",
    ]
    es = {r.label: r.cells[0] for r in table.rows}
    best = [lab for lab, cell in es.items() if cell.bold and cell.bold[0]]
    assert len(best) == 1 and "meanflow" in best[0].lower()
    flow_row = next(r for r in table.rows if r.label == "SwiftDiff + PrediFlow")
    assert flow_row.cells[-1].values[0].mean == pytest.approx(rank_tv(NARROW)) == 0.55
    md = to_markdown(build_tables(group_runs(load_runs(calib_sweep))))
    assert "### Calibration" in md


def test_rank_histogram_plot(calib_sweep: Path, tmp_path: Path) -> None:
    from prediflow.report.plots import plot_rank_histogram

    groups = group_runs(load_runs(calib_sweep))
    png = plot_rank_histogram(groups, tmp_path / "rank.png")
    assert png is not None and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    old = [g for g in groups if g.get("test/energy_score") is None]
    assert plot_rank_histogram(old, tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
