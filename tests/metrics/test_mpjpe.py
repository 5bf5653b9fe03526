"""MPJPE next to the whole-pose ADE (#16 item 4): hand-computed values, the sample rule, bounds,
and the keys every evaluation writes."""

from __future__ import annotations

import math

import pytest
import torch

import prediflow.evaluation as evaluation
from prediflow.metrics.accumulator import MotionMetrics
from prediflow.metrics.displacement import (
    MM_KEYS,
    MPJPE_KEYS,
    evaluate_samples,
    joint_distances,
    per_window_metrics,
)

F64 = torch.float64


def two_joint_case() -> tuple[torch.Tensor, torch.Tensor]:
    """1 window, 3 samples, T_p = 2, J = 2; ground truth at the origin.

    Per-joint errors (joint 0, joint 1) in frames 1 and 2:

    - A: (2, 2), (2, 2): d = 2√2, 2√2 -> ADE 2√2 = 2.828; MPJPE 2
    - B: (0, 3), (0, 3): d = 3, 3     -> ADE 3;           MPJPE 1.5
    - C: (0, 6), (0, 4): d = 6, 4     -> ADE 5;           MPJPE (3 + 2) / 2 = 2.5

    Spreading an error over joints raises the whole-pose norm less than it raises the mean
    per-joint error, so the two conventions pick different best samples (A by ADE, B by MPJPE).
    """
    pred = torch.zeros(1, 3, 2, 2, 3, dtype=F64)
    pred[0, 0, :, 0] = torch.tensor([2.0, 0.0, 0.0])
    pred[0, 0, :, 1] = torch.tensor([0.0, 0.0, 2.0])
    pred[0, 1, :, 1] = torch.tensor([0.0, 3.0, 0.0])
    pred[0, 2, 0, 1] = torch.tensor([0.0, 0.0, 6.0])
    pred[0, 2, 1, 1] = torch.tensor([4.0, 0.0, 0.0])
    return pred, torch.zeros(1, 2, 2, 3, dtype=F64)


def test_joint_distances_are_per_joint_euclidean() -> None:
    pred = torch.tensor([[[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 2.0]]], dtype=F64)
    e = joint_distances(pred, torch.zeros_like(pred))  # (T_p = 1, J = 3)
    torch.testing.assert_close(e, torch.tensor([[5.0, 0.0, 3.0]], dtype=F64))


def test_hand_computed_mpjpe_and_its_own_sample_rule() -> None:
    pred, gt = two_joint_case()
    out = per_window_metrics(pred, gt)
    expect = {
        "ade_best": 2 * math.sqrt(2),  # sample A
        "ade_median": 3.0,  # B
        "ade_worst": 5.0,  # C
        "mpjpe_best": 1.5,  # B: each metric takes the min over samples of its own value
        "mpjpe_median": 2.0,  # A
        "mpjpe_worst": 2.5,  # C
    }
    for k, v in expect.items():
        assert out[k].item() == pytest.approx(v, rel=1e-12), k
    # The ADE-best sample (A) has MPJPE 2, above mpjpe_best: not "the MPJPE of the ADE pick".
    e_a = joint_distances(pred[0, 0], gt[0]).mean().item()
    assert e_a == pytest.approx(2.0) and out["mpjpe_best"].item() < e_a


def test_lower_median_and_window_mean() -> None:
    """Window 0: the case above; window 1: S = 4 samples with MPJPE 4, 1, 3, 2 (J = 2)."""
    pred0, gt0 = two_joint_case()
    pred = torch.zeros(2, 4, 2, 2, 3, dtype=F64)
    pred[0, :3] = pred0[0]
    pred[0, 3] = pred0[0, 2]  # a second copy of C: min/median/max of {2, 1.5, 2.5, 2.5}
    for s, err in enumerate((4.0, 1.0, 3.0, 2.0)):
        pred[1, s, :, :, 0] = err  # both joints off by err in x in both frames: MPJPE err
    gt = torch.cat([gt0, torch.zeros(1, 2, 2, 3, dtype=F64)])
    out = per_window_metrics(pred, gt)
    torch.testing.assert_close(out["mpjpe_best"], torch.tensor([1.5, 1.0], dtype=F64))
    # Lower median of {1.5, 2, 2.5, 2.5} is 2; of {1, 2, 3, 4} it is 2 (never the mean 2.5).
    torch.testing.assert_close(out["mpjpe_median"], torch.tensor([2.0, 2.0], dtype=F64))
    torch.testing.assert_close(out["mpjpe_worst"], torch.tensor([2.5, 4.0], dtype=F64))
    # Equal joint errors: the whole-pose norm is exactly sqrt(J) times the MPJPE.
    torch.testing.assert_close(out["ade_best"][1], math.sqrt(2) * out["mpjpe_best"][1])
    means = evaluate_samples(pred, gt)
    assert means["mpjpe_best"].item() == pytest.approx(1.25)
    assert means["mpjpe_worst"].item() == pytest.approx(3.25)


def test_bounds_against_the_whole_pose_norm() -> None:
    """d_t / J <= mean_j e_tj <= d_t / sqrt(J), so ade_best / J <= mpjpe_best <= ade_best / √J."""
    g = torch.Generator().manual_seed(0)
    J = 34
    pred = torch.randn(4, 6, 5, J, 3, generator=g, dtype=F64)
    gt = torch.randn(4, 5, J, 3, generator=g, dtype=F64)
    out = per_window_metrics(pred, gt)
    for s in ("best", "median", "worst"):
        assert (out[f"mpjpe_{s}"] <= out[f"ade_{s}"] / math.sqrt(J) + 1e-12).all(), s
        assert (out[f"mpjpe_{s}"] >= out[f"ade_{s}"] / J - 1e-12).all(), s
    # Permuting the samples changes nothing.
    perm = torch.randperm(6, generator=g)
    other = per_window_metrics(pred[:, perm], gt)
    for k in MPJPE_KEYS:
        torch.testing.assert_close(out[k], other[k], rtol=0, atol=0)


def test_dtype_follows_pred_and_no_multimodal_mpjpe() -> None:
    pred, gt = two_joint_case()
    out = per_window_metrics(pred.float(), gt, [gt[0][None]])
    assert out["mpjpe_best"].dtype == torch.float32
    assert out["mpjpe_best"].item() == pytest.approx(1.5)
    assert not any("mpjpe" in k for k in MM_KEYS)
    assert set(MPJPE_KEYS) <= set(out)


def test_accumulator_reports_mpjpe_overall_and_per_group() -> None:
    pred, gt = two_joint_case()
    pred = torch.cat([pred, pred + 1.0])  # window 1: every sample shifted, errors change
    gt = torch.cat([gt, gt])
    meter = MotionMetrics(fps=1.0, horizons_s=(), group_names=["a", "b"])
    meter.update(pred[:1], gt[:1], groups=["a"])
    meter.update(pred[1:], gt[1:], groups=["b"])
    res = meter.compute()
    ref = evaluate_samples(pred, gt)
    for k in MPJPE_KEYS:
        torch.testing.assert_close(res[k], ref[k], msg=k)
    assert res["group/a/mpjpe_best"].item() == pytest.approx(1.5)


@pytest.fixture(scope="module")
def dm(tmp_path_factory: pytest.TempPathFactory, cache_dir):  # noqa: ANN001, ANN201
    from prediflow.tasks.common import setup_data
    from tests.conftest import compose_cfg, tiny_overrides

    tmp = tmp_path_factory.mktemp("mpjpe")
    return setup_data(compose_cfg("train", tiny_overrides(tmp, cache_dir)))


def test_every_evaluation_entry_has_mpjpe_next_to_ade(dm) -> None:  # noqa: ANN001
    from tests.helpers import tiny_model

    model = tiny_model(dm, "det")
    out = evaluation.evaluate_split(
        model, dm, "test", n=3, m=1, agg="mean", shrink_grid=(0.5,), progress=False
    )
    J = dm.n_joints
    for name, block in out.items():
        for s in ("best", "median", "worst"):
            assert 0 < block[f"mpjpe_{s}"] <= block[f"ade_{s}"] / math.sqrt(J) + 1e-9, name
    # The held pose by hand: mean over windows, frames and joints of each joint's error.
    ds = dm.eval_dataset("test")
    t_obs = dm.spec.t_obs
    errs = []
    for i in range(len(ds)):
        human = ds[i]["human"].double()  # (T, J, 3)
        held = human[t_obs - 1]
        errs.append((human[t_obs:] - held).norm(dim=-1).mean())
    hand = torch.stack(errs).mean().item()
    for s in ("best", "median", "worst"):
        assert out["last_frame"][f"mpjpe_{s}"] == pytest.approx(hand, rel=1e-5)


# ---------------------------------------------------------------------------- report


def _write(root, name, config, test, baselines=None):  # noqa: ANN001, ANN202
    import json

    d = root / name
    d.mkdir(parents=True)
    body = {"test": test, "val": test, "baselines": baselines or {}, "config": config}
    (d / "metrics.json").write_text(json.dumps(body))
    return d


def _bmw(ade: float, mpjpe: float | None = None) -> dict[str, float]:
    out = {}
    for m, x in (("ade", ade), ("fde", 2 * ade), ("mmade", ade), ("mmfde", 2 * ade)):
        out |= {f"{m}_best": x, f"{m}_median": x + 0.01, f"{m}_worst": x + 0.02}
    if mpjpe is not None:
        out |= {"mpjpe_best": mpjpe, "mpjpe_median": mpjpe + 0.001, "mpjpe_worst": mpjpe + 0.002}
    return out


CFG = {"refiner": "flow", "robot_cond": True, "agg": "mean", "predictor": "swiftdiff", "seed": 0}


def test_report_shows_both_conventions_and_old_runs_render(tmp_path) -> None:  # noqa: ANN001
    from prediflow.report import build_tables, group_runs, load_runs, to_csv, to_markdown

    new = {"predictor": _bmw(0.2, 0.034), "last_frame": _bmw(0.25, 0.043)}
    _write(tmp_path, "new", CFG, _bmw(0.15, 0.026), baselines=new)
    _write(tmp_path, "old", {**CFG, "refiner": "det"}, _bmw(0.16))  # written before MPJPE
    items = {i.key: i for i in build_tables(group_runs(load_runs(tmp_path)))}
    comp = items["comparison"]
    headers = [c.header for c in comp.columns]
    assert headers[1:4] == [
        "ADE-B/M/W (whole-pose L2, m)",
        "MPJPE-B/M/W (m)",
        "FDE-B/M/W (whole-pose L2, m)",
    ]
    rows = {r.label: r for r in comp.rows}
    mpjpe = [v.mean for v in rows["SwiftDiff + PrediFlow"].cells[2].values]
    assert mpjpe == pytest.approx([0.026, 0.027, 0.028])
    assert rows["SwiftDiff + Det. Interaction-aware Refiner"].cells[2].values == (None,) * 3
    assert rows["SwiftDiff + PrediFlow"].cells[2].bold[0]  # the only MPJPE among the refiners
    md = to_markdown(list(items.values()))
    assert (
        "| SwiftDiff + Det. Interaction-aware Refiner | – | 0.160 / 0.170 / 0.180 | – / – / – |"
        in md
    )
    assert "not a per-joint error" in comp.note and "MPJPE: mean over joints" in comp.note
    # Table I: the improvement of MPJPE by hand, (0.034 - 0.026) / 0.034.
    imp = items["improvement"]
    assert [c.header for c in imp.columns][1] == "MPJPE-B/M/W (m)"
    pct = imp.rows[2].cells[1].values[0].mean
    assert pct == pytest.approx((0.034 - 0.026) / 0.034 * 100)
    assert "MPJPE-B/M/W (m)" in to_csv(list(items.values()))


def test_report_without_any_mpjpe_has_no_mpjpe_column(tmp_path) -> None:  # noqa: ANN001
    from prediflow.report import build_tables, group_runs, load_runs, to_markdown

    _write(tmp_path, "old", CFG, _bmw(0.15), baselines={"predictor": _bmw(0.2)})
    items = build_tables(group_runs(load_runs(tmp_path)))
    md = to_markdown(items)
    assert "MPJPE-B/M/W" not in md and "ADE-B/M/W (whole-pose L2, m)" in md
    assert "not a per-joint error" in md and "MPJPE: mean" not in md


def test_end_of_run_summary_puts_mpjpe_next_to_ade() -> None:
    from prediflow.report.summary import format_summary, metric_rows

    metrics = {
        "config": {**CFG, "n": 4, "m": 2},
        "test": _bmw(0.15, 0.026) | {"apd": 1.0},
        "baselines": {"predictor": _bmw(0.2, 0.034), "last_frame": _bmw(0.25)},
    }
    rows = metric_rows(metrics)
    assert rows[0] == (
        "SwiftDiff + PrediFlow",
        "0.150 / 0.160 / 0.170",
        "0.026 / 0.027 / 0.028",
        "0.300 / 0.310 / 0.320",
        "1.000",
    )
    assert rows[2][2] == "- / - / -"  # a block written without MPJPE
    header = format_summary(metrics).splitlines()[1]
    assert "ADE b / m / w (whole-pose L2, m)" in header and "MPJPE b / m / w (m)" in header
    assert header.index("ADE b") < header.index("MPJPE") < header.index("FDE b")
