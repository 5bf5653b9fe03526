"""Metric protocol tests: hand-computed values, a numpy reference, invariances, accumulator."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from prediflow.metrics import (
    MotionMetrics,
    apd,
    evaluate_samples,
    horizon_errors,
    penetration_rate,
    per_window_metrics,
    point_segment_distance,
    time_inference,
)

F64 = torch.float64


def hand_case() -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
    """2 windows, 3 samples, T_p = 2, J = 1 (so the flattened norm is the joint norm)."""
    gt = torch.stack([torch.zeros(2, 1, 3), torch.ones(2, 1, 3)]).to(F64)  # (2, 2, 1, 3)
    off0 = torch.tensor(
        [
            [[3, 4, 0], [0, 0, 0]],  # d = [5, 0]: ADE 2.5, FDE 0
            [[1, 0, 0], [0, 0, 2]],  # d = [1, 2]: ADE 1.5, FDE 2
            [[0, 0, 0], [0, 0, 6]],  # d = [0, 6]: ADE 3.0, FDE 6
        ],
        dtype=F64,
    )
    off1 = torch.tensor(
        [
            [[0, 0, 0], [0, 0, 0]],  # d = [0, 0]: ADE 0, FDE 0
            [[2, 0, 0], [0, 0, 2]],  # d = [2, 2]: ADE 2, FDE 2
            [[0, 0, 1], [0, 0, 3]],  # d = [1, 3]: ADE 2, FDE 3
        ],
        dtype=F64,
    )
    pred = torch.stack([off0, off1])[:, :, :, None, :] + gt[:, None]  # (2, 3, 2, 1, 3)
    # Window 0 has a second ground truth equal to its sample 2: [(0,0,0), (0,0,6)].
    # Samples vs it: s0 d = [5, 6] (ADE 5.5, FDE 6); s1 d = [1, 4] (2.5, 4); s2 d = [0, 0].
    alt = off0[2][:, None, :] + gt[0]
    mm_gt = [torch.stack([gt[0], alt]), gt[1][None]]
    return pred, gt, mm_gt


def test_hand_computed_ade_fde() -> None:
    pred, gt, mm_gt = hand_case()
    out = per_window_metrics(pred, gt, mm_gt)
    expect = {
        "ade_best": [1.5, 0.0],
        "ade_median": [2.5, 2.0],
        "ade_worst": [3.0, 2.0],
        "fde_best": [0.0, 0.0],
        "fde_median": [2.0, 2.0],
        "fde_worst": [6.0, 3.0],
        # J = 1: the per-joint error is the whole-pose norm, so MPJPE = ADE.
        "mpjpe_best": [1.5, 0.0],
        "mpjpe_median": [2.5, 2.0],
        "mpjpe_worst": [3.0, 2.0],
        # window 0: gt0 gives ADE {2.5, 1.5, 3}, FDE {0, 2, 6}; alt gives ADE {5.5, 2.5, 0},
        # FDE {6, 4, 0}; mean over the two GTs of min / median / max.
        "mmade_best": [0.75, 0.0],
        "mmade_median": [2.5, 2.0],
        "mmade_worst": [4.25, 2.0],
        "mmfde_best": [0.0, 0.0],
        "mmfde_median": [3.0, 2.0],
        "mmfde_worst": [6.0, 3.0],
    }
    assert set(out) == set(expect)
    for k, v in expect.items():
        torch.testing.assert_close(out[k], torch.tensor(v, dtype=F64), msg=k)
    means = evaluate_samples(pred, gt, mm_gt)
    for k, v in expect.items():
        torch.testing.assert_close(means[k], torch.tensor(np.mean(v), dtype=F64), msg=k)
    assert not any(k.startswith("mm") for k in evaluate_samples(pred, gt))


def test_flattened_norm_not_mpjpe() -> None:
    # Two joints displaced by 3 and 4: flattened L2 = 5, MPJPE = 3.5 (its own key).
    gt = torch.zeros(1, 1, 2, 3, dtype=F64)
    pred = torch.tensor([[3.0, 0, 0], [0, 4.0, 0]], dtype=F64).reshape(1, 1, 1, 2, 3)
    out = evaluate_samples(pred, gt)
    assert out["ade_best"].item() == pytest.approx(5.0)
    assert out["mpjpe_best"].item() == pytest.approx(3.5)


def test_lower_median_even_samples() -> None:
    # S = 4 samples at distances 4, 1, 3, 2: lower median is 2, not 2.5.
    gt = torch.zeros(1, 1, 1, 3, dtype=F64)
    pred = torch.zeros(1, 4, 1, 1, 3, dtype=F64)
    pred[0, :, 0, 0, 0] = torch.tensor([4.0, 1.0, 3.0, 2.0])
    out = evaluate_samples(pred, gt)
    assert out["ade_median"].item() == 2.0
    assert out["fde_median"].item() == 2.0
    assert out["ade_best"].item() == 1.0 and out["ade_worst"].item() == 4.0


def numpy_reference(pred: np.ndarray, gt: np.ndarray, mm_gt: list[np.ndarray]) -> dict:
    """Straightforward loop implementation of the protocol."""

    def lower_median(v: list[float]) -> float:
        return sorted(v)[(len(v) - 1) // 2]

    B, S = pred.shape[:2]
    res: dict[str, list[float]] = {}

    def add(key: str, values: list[float]) -> None:
        for stat, f in (("best", min), ("median", lower_median), ("worst", max)):
            res.setdefault(f"{key}_{stat}", []).append(f(values))

    for b in range(B):
        ades, fdes, mpjpes = [], [], []
        for s in range(S):
            d = [np.sqrt(np.sum((pred[b, s, t] - gt[b, t]) ** 2)) for t in range(gt.shape[1])]
            ades.append(float(np.mean(d)))
            fdes.append(float(d[-1]))
            e = [
                np.sqrt(np.sum((pred[b, s, t, j] - gt[b, t, j]) ** 2))
                for t in range(gt.shape[1])
                for j in range(gt.shape[2])
            ]
            mpjpes.append(float(np.mean(e)))
        add("ade", ades)
        add("fde", fdes)
        add("mpjpe", mpjpes)
        per_g: dict[str, list[float]] = {}
        for g in mm_gt[b]:
            d = np.sqrt(((pred[b] - g[None]) ** 2).reshape(S, g.shape[0], -1).sum(-1))  # (S, T)
            for stat, f in (("best", min), ("median", lower_median), ("worst", max)):
                per_g.setdefault(f"mmade_{stat}", []).append(f(list(d.mean(1))))
                per_g.setdefault(f"mmfde_{stat}", []).append(f(list(d[:, -1])))
        for k, v in per_g.items():
            res.setdefault(k, []).append(float(np.mean(v)))
    return {k: np.mean(v) for k, v in res.items()}


def random_case(seed: int, B: int = 3, S: int = 4, Tp: int = 5, J: int = 2):
    g = torch.Generator().manual_seed(seed)
    pred = torch.randn(B, S, Tp, J, 3, generator=g, dtype=F64)
    gt = torch.randn(B, Tp, J, 3, generator=g, dtype=F64)
    mm_gt = [
        torch.cat([gt[b : b + 1], torch.randn(b, Tp, J, 3, generator=g, dtype=F64)])
        for b in range(B)
    ]
    return pred, gt, mm_gt


def test_agrees_with_numpy_reference() -> None:
    pred, gt, mm_gt = random_case(0)
    ours = evaluate_samples(pred, gt, mm_gt)
    ref = numpy_reference(pred.numpy(), gt.numpy(), [m.numpy() for m in mm_gt])
    assert set(ours) == set(ref)
    for k, v in ref.items():
        assert ours[k].item() == pytest.approx(v, rel=1e-12), k


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), perm_seed=st.integers(0, 10_000))
def test_permutation_invariance_over_samples(seed: int, perm_seed: int) -> None:
    pred, gt, mm_gt = random_case(seed, B=2, S=5, Tp=3, J=1)
    perm = torch.randperm(5, generator=torch.Generator().manual_seed(perm_seed))
    a = per_window_metrics(pred, gt, mm_gt) | {"apd": apd(pred)}
    b = per_window_metrics(pred[:, perm], gt, mm_gt) | {"apd": apd(pred[:, perm])}
    for k in a:
        torch.testing.assert_close(a[k], b[k], msg=k)


def test_bad_inputs_raise() -> None:
    pred, gt, mm_gt = random_case(1)
    with pytest.raises(ValueError, match=r"\(B, S, T_p, J, 3\)"):
        evaluate_samples(pred[0], gt)
    with pytest.raises(ValueError, match=r"\(B, T_p, J, 3\)"):
        evaluate_samples(pred, gt[:, :-1])
    bad = pred.clone()
    bad[0, 0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        evaluate_samples(bad, gt)
    with pytest.raises(ValueError, match="G_b"):
        evaluate_samples(pred, gt, [m[:0] for m in mm_gt])
    with pytest.raises(ValueError, match="list of B"):
        evaluate_samples(pred, gt, mm_gt[:1])


def test_dtype_follows_pred() -> None:
    pred, gt, mm_gt = random_case(2)
    out = evaluate_samples(pred.float(), gt, mm_gt)
    assert all(v.dtype == torch.float32 for v in out.values())


def test_horizon_errors() -> None:
    pred, gt, _ = random_case(3, Tp=4)
    # fps = 2: 0.5 s -> frame 0, 1 s -> frame 1, 2 s -> frame 3 (the last, i.e. FDE).
    out = horizon_errors(pred, gt, fps=2.0, horizons_s=(0.5, 1.0, 2.0))
    assert list(out) == [
        f"fde_{h}s_{s}" for h in ("0.5", "1", "2") for s in ("best", "median", "worst")
    ]
    full = per_window_metrics(pred, gt)
    for s in ("best", "median", "worst"):
        torch.testing.assert_close(out[f"fde_2s_{s}"], full[f"fde_{s}"])
    d1 = torch.linalg.vector_norm((pred - gt[:, None])[:, :, 1].flatten(2), dim=-1)  # (B, S)
    torch.testing.assert_close(out["fde_1s_best"], d1.min(dim=1).values)
    torch.testing.assert_close(out["fde_1s_median"], d1.median(dim=1).values)
    with pytest.raises(ValueError, match="outside"):
        horizon_errors(pred, gt, fps=2.0, horizons_s=(2.5,))


def test_apd_hand_computed_and_single_sample() -> None:
    pred = torch.zeros(2, 3, 1, 1, 3, dtype=F64)
    pred[0, 1, 0, 0] = torch.tensor([3.0, 4.0, 0.0])  # pairs 5, 0, 5 -> 10/3
    pred[1, :, 0, 0, 0] = torch.tensor([0.0, 1.0, 2.0])  # pairs 1, 2, 1 -> 4/3
    torch.testing.assert_close(apd(pred), torch.tensor([10 / 3, 4 / 3], dtype=F64))
    torch.testing.assert_close(apd(pred[:, :1]), torch.zeros(2, dtype=F64))


def test_apd_matches_pairwise_loop() -> None:
    pred, _, _ = random_case(4, B=2, S=5, Tp=3, J=2)
    flat = pred.reshape(2, 5, -1).numpy()
    ref = [
        np.mean([np.linalg.norm(f[i] - f[j]) for i, j in itertools.combinations(range(5), 2)])
        for f in flat
    ]
    torch.testing.assert_close(apd(pred), torch.tensor(ref, dtype=F64))


def test_point_segment_distance() -> None:
    a = torch.tensor([0.0, 0.0, 0.0], dtype=F64)
    b = torch.tensor([1.0, 0.0, 0.0], dtype=F64)
    p = torch.tensor([[0.5, 0.3, 0.0], [2.0, 0.0, 0.0], [-0.3, 0.4, 0.0], [0.2, 0.0, 0.0]])
    d = point_segment_distance(p.to(F64), a, b)
    torch.testing.assert_close(d, torch.tensor([0.3, 1.0, 0.5, 0.0], dtype=F64))
    # A degenerate segment is a point.
    d0 = point_segment_distance(torch.tensor([3.0, 4.0, 0.0]), torch.zeros(3), torch.zeros(3))
    assert d0.item() == pytest.approx(5.0)


def test_penetration_rate_hand_geometry() -> None:
    robot = torch.zeros(2, 2, 2, 3, dtype=F64)  # (B, T_p, K, 3): link 0-1 from origin to x = 1
    robot[:, :, 1, 0] = 1.0
    robot[1] += 10.0  # window 1: robot far away
    pred = torch.zeros(2, 2, 2, 2, 3, dtype=F64)  # (B, S, T_p, J, 3)
    pred[..., 1, :] = torch.tensor([5.0, 5.0, 5.0])  # joint 1 never close
    pred[:, 0, 0, 0] = torch.tensor([0.5, 0.3, 0.0])  # d = 0.3 < 0.5: hit
    pred[:, 0, 1, 0] = torch.tensor([2.0, 0.0, 0.0])  # d = 1: miss
    pred[:, 1, 0, 0] = torch.tensor([0.5, 0.5, 0.0])  # d = 0.5 exactly: miss (strict)
    pred[:, 1, 1, 0] = torch.tensor([0.25, -0.25, 0.0])  # d = 0.25: hit
    rate = penetration_rate(pred, robot, links=[(0, 1)], radius=0.5)
    torch.testing.assert_close(rate, torch.tensor([0.5, 0.0], dtype=F64))
    with pytest.raises(ValueError, match="out of range"):
        penetration_rate(pred, robot, links=[(0, 2)], radius=0.5)


def accumulator_data(B: int = 7):
    pred, gt, mm_gt = random_case(5, B=B, S=3, Tp=4, J=2)
    robot = torch.randn(B, 4, 3, 3, generator=torch.Generator().manual_seed(6), dtype=F64)
    groups = ["a", "b", "a", "a", "b", "a", "b"][:B]
    return pred, gt, mm_gt, robot, groups


def make_metric() -> MotionMetrics:
    return MotionMetrics(
        fps=2.0,
        horizons_s=(0.5, 2.0),
        robot_links=[(0, 1), (1, 2)],
        penetration_radius=1.0,
        group_names=["a", "b", "c"],
    )


def test_accumulator_batch_size_invariance_and_groups() -> None:
    pred, gt, mm_gt, robot, groups = accumulator_data()
    one = make_metric()
    one.update(pred, gt, mm_gt, robot, groups)
    res_one = one.compute()

    three = make_metric()
    for lo, hi in ((0, 2), (2, 6), (6, 7)):
        three.update(pred[lo:hi], gt[lo:hi], mm_gt[lo:hi], robot[lo:hi], groups[lo:hi])
    res_three = three.compute()
    assert set(res_one) == set(res_three)
    for k in res_one:
        torch.testing.assert_close(res_one[k], res_three[k], rtol=1e-12, atol=0.0, msg=k)

    expected = evaluate_samples(pred, gt, mm_gt)
    for k, v in expected.items():
        torch.testing.assert_close(res_one[k], v, msg=k)
    torch.testing.assert_close(res_one["apd"], apd(pred).mean())
    rate = penetration_rate(pred, robot, [(0, 1), (1, 2)], 1.0)
    torch.testing.assert_close(res_one["penetration_rate"], rate.mean())
    assert "fde_0.5s_best" in res_one and "fde_2s_worst" in res_one

    sel = torch.tensor([g == "a" for g in groups])
    in_a = evaluate_samples(
        pred[sel], gt[sel], [m for m, g in zip(mm_gt, groups, strict=True) if g == "a"]
    )
    for k, v in in_a.items():
        torch.testing.assert_close(res_one[f"group/a/{k}"], v, msg=k)
    assert not any(k.startswith("group/c/") for k in res_one)  # no window labelled c


def test_accumulator_optional_parts_and_errors() -> None:
    pred, gt, _, _, groups = accumulator_data()
    m = make_metric()
    m.update(pred, gt)
    res = m.compute()
    assert "ade_best" in res and "apd" in res
    assert not any(k.startswith(("mm", "penetration", "group/")) for k in res)
    with pytest.raises(ValueError, match="unknown group"):
        m.update(pred, gt, groups=["z"] * pred.shape[0])
    with pytest.raises(ValueError, match="penetration_radius"):
        MotionMetrics(fps=60.0, robot_links=[(0, 1)])


def test_time_inference_keys() -> None:
    calls = []

    def fn() -> None:
        calls.append(torch.is_inference_mode_enabled())

    out = time_inference(fn, torch.device("cpu"), n_warmup=2, n_runs=3)
    assert len(calls) == 5 and all(calls)
    assert set(out) >= {"mean_s", "std_s", "median_s", "n_runs", "device"}
    assert out["n_runs"] == 3 and out["mean_s"] >= 0.0 and out["std_s"] >= 0.0
    assert "cpu" in out["device"] and "threads" in out["device"]
    with pytest.raises(ValueError):
        time_inference(fn, torch.device("cpu"), n_runs=0)


def test_squared_capsule_distance_matches_the_three_vector_form() -> None:
    """The expanded form used by penetration_rate equals |p - closest point|², point segments
    (a == b) included, and the rate agrees with a direct evaluation of the definition."""
    from prediflow.metrics.penetration import squared_capsule_distance

    gen = torch.Generator().manual_seed(0)
    p = torch.randn(2, 3, 5, 4, 3, generator=gen, dtype=torch.float64)  # (B, S, T_p, J, 3)
    a = torch.randn(2, 5, 3, 3, generator=gen, dtype=torch.float64)  # (B, T_p, E, 3)
    b = torch.randn(2, 5, 3, 3, generator=gen, dtype=torch.float64)
    b[:, :, 0] = a[:, :, 0]  # a point segment
    d2 = squared_capsule_distance(p, a, b - a)
    ref = point_segment_distance(p[..., None, :], a[:, None, :, None], b[:, None, :, None]) ** 2
    torch.testing.assert_close(d2, ref, rtol=0, atol=1e-12)
    robot = torch.cat([a[:, :, :1], b[:, :, :1], a[:, :, 1:2]], dim=2)  # (B, T_p, 3, 3)
    links = [(0, 1), (1, 2)]  # (a0, a0) degenerate, then (a0, a1)
    seg_a, seg_b = robot[:, :, [0, 1]], robot[:, :, [1, 2]]
    dist = point_segment_distance(
        p[..., None, :], seg_a[:, None, :, None], seg_b[:, None, :, None]
    )
    expected = (dist.amin(dim=(-2, -1)) < 0.8).double().mean(dim=(1, 2))
    torch.testing.assert_close(penetration_rate(p, robot, links, 0.8), expected)
