"""Analytic tests of the flow-matching core (path, loss, alpha, solver)."""

from __future__ import annotations

import math

import pytest
import torch

from prediflow.flow import (
    estimate_alpha,
    flow_matching_loss,
    integrate,
    sample_path,
    sample_times,
    solver_times,
)


def test_sample_path_endpoints_and_velocity():
    g = torch.Generator().manual_seed(0)
    x1, x0 = torch.randn(3, 4, 5, generator=g), torch.randn(3, 4, 5, generator=g)
    s = sample_path(x1, x0, torch.tensor([0.0, 1.0, 0.25]))
    torch.testing.assert_close(s.x_t[0], x0[0])
    torch.testing.assert_close(s.x_t[1], x1[1])
    torch.testing.assert_close(s.x_t[2], 0.25 * x1[2] + 0.75 * x0[2])
    torch.testing.assert_close(s.target_velocity, x1 - x0)
    with pytest.raises(ValueError):
        sample_path(x1, x0[:2], torch.zeros(3))
    with pytest.raises(ValueError):
        sample_path(x1, x0, torch.zeros(2))


def test_flow_matching_loss_is_mse():
    a, b = torch.tensor([[1.0, 2.0]]), torch.tensor([[0.0, 0.0]])
    assert flow_matching_loss(a, b).item() == pytest.approx(2.5)


def test_estimate_alpha_on_known_variance():
    g = torch.Generator().manual_seed(0)
    r = 0.02 * torch.randn(400, 20, 15, generator=g, dtype=torch.float64)
    assert estimate_alpha(r) == pytest.approx(50.0, rel=0.01)
    # Pooled over everything: two halves with different stds give one pooled value.
    pooled = torch.cat([torch.full((1, 2, 3), 1.0), torch.full((1, 2, 3), -1.0)])
    assert estimate_alpha(pooled) == pytest.approx(1.0 / pooled.std().item())
    with pytest.raises(ValueError):
        estimate_alpha(torch.zeros(4, 2, 3))
    with pytest.raises(ValueError):
        estimate_alpha(torch.tensor([[[1.0, float("nan")]]]))


def test_euler_exact_for_constant_velocity_one_step():
    x0 = torch.randn(4, 3, dtype=torch.float64)
    c = torch.randn(4, 3, dtype=torch.float64)
    out = integrate(lambda x, t: c, x0, n_steps=1)
    torch.testing.assert_close(out, x0 + c)


def test_euler_exact_for_time_linear_velocity():
    # u(x, t) = a + b t is linear in t: Euler is not exact but midpoint is; Euler with
    # u depending on time only (a constant field) is exact for any n_steps.
    x0 = torch.zeros(2, 1, dtype=torch.float64)
    a, b = 1.5, 2.0
    for n in (1, 3, 8):
        mid = integrate(lambda x, t: a + b * t[:, None] + 0 * x, x0, n, "midpoint")
        torch.testing.assert_close(mid, x0 + a + b / 2)
        eul = integrate(lambda x, t: torch.full_like(x, a), x0, n, "euler")
        torch.testing.assert_close(eul, x0 + a)


def test_euler_on_straight_ot_field_is_exact():
    # The OT conditional field of a single target x1: u(x, t) = (x1 - x) / (1 - t).
    # Along its straight path, Euler from t=0 lands on x1 with any number of steps.
    x1 = torch.randn(5, 2, dtype=torch.float64)
    x0 = torch.randn(5, 2, dtype=torch.float64)
    for n in (1, 4):
        out = integrate(lambda x, t: (x1 - x) / (1 - t[:, None]), x0, n)
        torch.testing.assert_close(out, x1)


def test_midpoint_is_second_order_and_euler_first_order():
    x0 = torch.ones(1, 1, dtype=torch.float64)

    def err(n, method):
        return (integrate(lambda x, t: x, x0, n, method) - math.e).abs().item()

    assert err(8, "midpoint") / err(16, "midpoint") == pytest.approx(4.0, rel=0.1)
    assert err(8, "euler") / err(16, "euler") == pytest.approx(2.0, rel=0.1)


def test_integrate_validates_arguments():
    x0 = torch.zeros(1, 1)
    for bad in (0, 1001, 2.0):
        with pytest.raises(ValueError):
            integrate(lambda x, t: x, x0, bad)
    with pytest.raises(ValueError):
        integrate(lambda x, t: x, x0, 1, "rk4")


def test_integrate_passes_batch_times():
    seen = []
    integrate(lambda x, t: seen.append(t.clone()) or torch.zeros_like(x), torch.zeros(3, 2), 4)
    assert [s.tolist() for s in seen] == [[k / 4] * 3 for k in range(4)]


@pytest.mark.parametrize(("n_steps", "method"), [(1, "euler"), (4, "euler"), (3, "midpoint")])
def test_solver_times_are_the_times_integrate_queries(n_steps, method):
    seen: list[float] = []

    def velocity(x, t):
        seen.append(float(t[0]))
        return torch.zeros_like(x)

    integrate(velocity, torch.zeros(2, 3), n_steps, method)
    grid = solver_times(n_steps, method)
    assert sorted(set(round(s, 6) for s in seen)) == [round(float(g), 6) for g in grid]
    torch.testing.assert_close(solver_times(1), torch.zeros(1))


def test_sample_times_grid_share():
    torch.manual_seed(0)
    t = sample_times(20_000)  # uniform
    assert float(t.min()) >= 0.0 and float(t.max()) < 1.0
    assert float(t.mean()) == pytest.approx(0.5, abs=0.01)
    assert float((t == 0).float().mean()) == 0.0
    grid = torch.tensor([0.0, 0.5])
    t = sample_times(20_000, grid, 0.3)
    on = (t == 0.0) | (t == 0.5)
    assert float(on.float().mean()) == pytest.approx(0.3, abs=0.015)
    assert float((t == 0.0).float().mean()) == pytest.approx(0.15, abs=0.01)
    assert torch.isin(sample_times(100, grid, 1.0), grid).all()
    with pytest.raises(ValueError, match="grid_frac"):
        sample_times(4, grid, 1.5)
    with pytest.raises(ValueError, match="grid"):
        sample_times(4, None, 0.5)
