"""MeanFlow (issue #15): the identity on an analytic flow, one-step spread, the refiner end to end.

Analytic case: source N(0, 1), target N(mu, sigma^2), independent coupling, linear path
``z_t = t x_1 + (1 - t) x_0``. The marginal at t is N(t mu, s(t)^2) with
``s(t)^2 = t^2 sigma^2 + (1 - t)^2``; the ODE trajectories are ``z_t = t mu + s(t) xi`` (xi fixed),
so ``v(z, t) = mu + s'(t) / s(t) (z - t mu)`` and the flow map from t to r is
``z_r = r mu + s(r) / s(t) (z_t - t mu)``, whence ``u(z, r, t) = (z_r - z) / (r - t)``.
One step from t = 0 is ``z_1 = mu + sigma z_0``: the target distribution, where one Euler step
of ``v`` gives ``z_0 + v(z_0, 0) = mu`` for every z_0.
"""

from __future__ import annotations

import pytest
import torch
from torch import Tensor, nn

from prediflow.flow import sample_path
from prediflow.flow.meanflow import (
    adaptive_loss,
    mean_flow_sample,
    mean_flow_target,
    sample_base_times,
    sample_interval_times,
)
from prediflow.models.refiners import FlowRefiner, MeanFlowRefiner
from tests.helpers import fit_conf_refiner_two_steps, train_on_two_point_residuals

F64 = torch.float64
MU, SIGMA = 1.5, 0.4


def _s(t: Tensor) -> Tensor:
    return (t**2 * SIGMA**2 + (1 - t) ** 2).sqrt()


def true_v(z: Tensor, t: Tensor) -> Tensor:
    """Marginal velocity of the Gaussian flow; z (B, 1), t (B,)."""
    ds = (t * SIGMA**2 - (1 - t)) / _s(t)
    return MU + (ds / _s(t))[:, None] * (z - t[:, None] * MU)


def true_u(z: Tensor, r: Tensor, t: Tensor) -> Tensor:
    """Average velocity from t to r (r != t) of the Gaussian flow; z (B, 1), r and t (B,)."""
    z_r = r[:, None] * MU + (_s(r) / _s(t))[:, None] * (z - t[:, None] * MU)
    return (z_r - z) / (r - t)[:, None]


def test_target_construction_returns_the_true_average_velocity() -> None:
    g = torch.Generator().manual_seed(0)
    B = 64
    a, b = torch.rand(B, generator=g, dtype=F64), torch.rand(B, generator=g, dtype=F64)
    t, r = torch.minimum(a, b) * 0.9, torch.maximum(a, b) * 0.9 + 0.1  # r - t >= 0.1 > 0
    z = t[:, None] * MU + _s(t)[:, None] * torch.randn(B, 1, generator=g, dtype=F64)
    u, target = mean_flow_target(true_u, z, r, t, true_v(z, t))
    torch.testing.assert_close(u, true_u(z, r, t))
    torch.testing.assert_close(target, u, rtol=1e-10, atol=1e-10)  # u = v - (t - r) du/dt
    # The identity also holds with the paper's ordering r < t (the flow run backwards).
    u_b, target_b = mean_flow_target(true_u, z, t * 0.5, t + 0.05, true_v(z, t + 0.05))
    torch.testing.assert_close(target_b, u_b, rtol=1e-10, atol=1e-10)
    # A wrong velocity (the sign flipped) breaks it: the check is not vacuous.
    _, wrong = mean_flow_target(true_u, z, r, t, -true_v(z, t))
    assert (wrong - u).abs().max() > 0.1


def test_one_step_of_the_true_u_reproduces_the_target() -> None:
    z0 = torch.randn(20000, 1, generator=torch.Generator().manual_seed(1), dtype=F64)
    one = mean_flow_sample(true_u, z0, 1)
    torch.testing.assert_close(one, MU + SIGMA * z0)  # exactly the target's transport map
    assert abs(one.mean().item() - MU) < 0.01 and abs(one.std().item() - SIGMA) < 0.01
    torch.testing.assert_close(mean_flow_sample(true_u, z0, 3), one)  # any n_steps, same point
    # Plain flow matching's one Euler step lands on the mean for every z0 (docs/method.md).
    euler = z0 + true_v(z0, torch.zeros(z0.shape[0], dtype=F64))
    torch.testing.assert_close(euler, torch.full_like(z0, MU))


def test_interval_times() -> None:
    g = torch.Generator().manual_seed(2)
    t, r = sample_interval_times(1000, 0.75, "logit_normal", 0.4, 1.0, generator=g)
    assert t.shape == r.shape == (1000,) and bool((t <= r).all())
    assert bool(((t > 0) & (r < 1)).all())
    assert int((t == r).sum()) == 750  # exactly round(equal_frac B) rows have r = t
    # mu = 0.4 (the paper's -0.4 with its t = 1 noise) puts most times on the data side.
    assert sample_base_times(20000, "logit_normal", 0.4, 1.0, generator=g).mean() > 0.55
    u = sample_base_times(20000, "uniform", generator=g)
    assert abs(u.mean().item() - 0.5) < 0.01
    t, r = sample_interval_times(8, 0.0, "uniform", generator=g)
    assert bool((t < r).all())
    with pytest.raises(ValueError, match="equal_frac"):
        sample_interval_times(8, 1.5)
    with pytest.raises(ValueError, match="time distribution"):
        sample_base_times(8, "beta")


def test_the_tangent_defaults_to_v_and_is_detached() -> None:
    torch.manual_seed(0)
    net = _ToyNet()
    z, v = torch.randn(5, 1), torch.randn(5, 1)
    t, r = torch.rand(5) * 0.5, 0.5 + torch.rand(5) * 0.5
    u, target = mean_flow_target(net, z, r, t, v)
    u2, target2 = mean_flow_target(net, z, r, t, v, v.clone().requires_grad_(True))
    torch.testing.assert_close(target, target2)
    assert not target2.requires_grad
    with pytest.raises(ValueError, match="tangent"):
        mean_flow_target(net, z, r, t, v, torch.randn(5, 2))
    with pytest.raises(ValueError, match="tangent must be one of"):
        MeanFlowRefiner(L, D, None, **NET, tangent="marginal")


def test_boundary_pairs_span_the_whole_interval_and_leave_the_other_draws() -> None:
    plain = sample_interval_times(16, 0.5, generator=torch.Generator().manual_seed(3))
    t, r = sample_interval_times(
        16, 0.5, boundary_frac=0.25, generator=torch.Generator().manual_seed(3)
    )
    whole = (t == 0) & (r == 1)
    assert int(whole.sum()) == 4 and int((t == r).sum()) == 8  # 0.25 B and 0.5 B rows
    torch.testing.assert_close(t[~whole], plain[0][~whole])  # the same draws elsewhere
    torch.testing.assert_close(r[~whole], plain[1][~whole])
    assert bool((plain[0] == plain[1])[whole].logical_not().all()), "boundary rows had r != t"
    with pytest.raises(ValueError, match="boundary_frac"):
        sample_interval_times(8, 0.75, boundary_frac=0.5)


def test_a_flow_refiners_weights_start_meanflow_as_that_flow_refiner() -> None:
    """init_refiner from a flow run: the interval embedding's zero init makes u(z, r, t) the
    flow's velocity v(z, t) for every r, so the warm start begins where the flow refiner is."""
    torch.manual_seed(0)
    flow = _perturbed(FlowRefiner(L, D, 3, **NET)).eval()
    flow.set_alpha(2.0)
    mf = MeanFlowRefiner(L, D, 3, **NET).eval()
    missing, unexpected = mf.load_state_dict(mf.warm_start_state(flow.state_dict()), strict=False)
    assert not unexpected and {k.split(".gap.")[0] for k in missing} == {"net.time_embed"}
    y_init, h, cr, z = (torch.randn(3, L, k) for k in (D, D, 3, D))
    t = torch.tensor([0.0, 0.3, 0.9])
    v = flow.velocity(z, t, y_init, h, cr)
    torch.testing.assert_close(mf.velocity(z, t, y_init, h, cr), v)
    torch.testing.assert_close(mf.average_velocity(z, torch.ones(3), t, y_init, h, cr), v)
    assert float(mf.alpha) == 2.0
    with pytest.raises(RuntimeError, match="Missing key"):  # the flow file lacks the gap
        MeanFlowRefiner(L, D, 3, **NET).load_state_dict(flow.state_dict())


def test_adaptive_loss_weights() -> None:
    err = torch.tensor([[3.0, 4.0], [0.0, 1.0]], requires_grad=True)  # ||err||^2 = 25, 1
    torch.testing.assert_close(adaptive_loss(err, p=0.0), torch.tensor(13.0))
    loss = adaptive_loss(err, p=1.0, c=1e-3)
    torch.testing.assert_close(loss, torch.tensor((25 / 25.001 + 1 / 1.001) / 2))
    loss.backward()  # the weight is a constant: d/d err = w * 2 err / B
    torch.testing.assert_close(err.grad[0], 2 * err.detach()[0] / 25.001 / 2)
    with pytest.raises(ValueError, match="p >= 0"):
        adaptive_loss(err, p=-1.0)


def test_target_is_detached_and_u_keeps_its_graph() -> None:
    lin = nn.Linear(3, 1).double()
    fn = lambda z, r, t: lin(torch.cat([z, r[:, None], t[:, None]], dim=1))  # noqa: E731
    z, v = torch.randn(5, 1, dtype=F64), torch.randn(5, 1, dtype=F64)
    t = torch.rand(5, dtype=F64)
    u, target = mean_flow_target(fn, z, t + 0.1, t, v)
    assert u.requires_grad and not target.requires_grad
    # du/dt = v w_z + w_t for the linear map, so target = v - (t - r)(v w_z + w_t).
    w_z, w_t = lin.weight[0, 0].item(), lin.weight[0, 2].item()
    torch.testing.assert_close(target, v + 0.1 * (v * w_z + w_t))
    u.sum().backward()
    assert lin.weight.grad is not None


class _ToyNet(nn.Module):
    """u(z, r, t) = MLP(z, t, r - t) for 1-D data."""

    def __init__(self) -> None:
        super().__init__()
        self.f = nn.Sequential(nn.Linear(3, 64), nn.SiLU(), nn.Linear(64, 64), nn.SiLU())
        self.out = nn.Linear(64, 1)

    def forward(self, z: Tensor, r: Tensor, t: Tensor) -> Tensor:
        return self.out(self.f(torch.stack([z[:, 0], t, r - t], dim=-1)))


def _train_toy(meanflow: bool, steps: int = 400, model_tangent: bool = False) -> Tensor:
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    net = _ToyNet()
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    for _ in range(steps):
        x1 = torch.where(torch.rand(256, 1, generator=g) < 0.5, -1.0, 1.0)  # two points +-1
        x0 = torch.randn(256, 1, generator=g)
        if meanflow:
            t, r = sample_interval_times(256, 0.75, "logit_normal", 0.4, 1.0, generator=g)
        else:  # plain flow matching: r = t always, so the target is the velocity x1 - x0
            t = torch.rand(256, generator=g)
            r = t
        path = sample_path(x1, x0, t)
        tangent = None
        if model_tangent:  # the improved MeanFlow's: the net's own instantaneous velocity
            with torch.no_grad():
                tangent = net(path.x_t, t, t)
        u, target = mean_flow_target(net, path.x_t, r, t, path.target_velocity, tangent)
        loss = adaptive_loss(u - target, p=0.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return mean_flow_sample(net, torch.randn(4000, 1, generator=g), 1)  # one step


# slow: trains for hundreds of steps (make test-all); the fast suite keeps the short checks.
@pytest.mark.slow
def test_tiny_meanflow_net_keeps_the_spread_in_one_step() -> None:
    one = _train_toy(meanflow=True)
    flow = _train_toy(meanflow=False)
    assert 0.75 < one.std().item() < 1.35  # the target's spread is 1 (points at +-1)
    assert (one.abs() > 0.5).float().mean() > 0.6  # and most samples sit near a mode
    assert flow.std().item() < 0.4  # one Euler step of the flow collapses toward the mean 0
    model = _train_toy(meanflow=True, model_tangent=True)
    assert 0.75 < model.std().item() < 1.35 and (model.abs() > 0.5).float().mean() > 0.6


# --------------------------------------------------------------------------------- refiner
L, D = 4, 6
NET = dict(latent=32, depth=1, n_heads=2, ff_dim=32, dropout=0.0)


def _perturbed(ref: nn.Module, scale: float = 0.1) -> nn.Module:
    with torch.no_grad():
        for p in ref.parameters():
            p.add_(scale * torch.randn_like(p))
    return ref


def test_refiner_at_init_and_shapes() -> None:
    torch.manual_seed(0)
    ref = MeanFlowRefiner(L, D, 3, **NET, n_steps=2).eval()
    ref.set_alpha(4.0)
    y_init, h, r = torch.randn(2, 3, L, D), torch.randn(2, L, D), torch.randn(2, L, 3)
    res = ref.refine_residuals(y_init, h, r, m=5, generator=torch.Generator().manual_seed(0))
    noise = torch.randn(2 * 3 * 5, L, D, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(res, noise.reshape(2, 3, 5, L, D) / 4.0)  # u = 0 at init
    assert ref.refine(y_init, h, r, m=5, agg="all").shape == (2, 15, L, D)
    assert ref.refine(y_init, h, r, m=5).shape == (2, 3, L, D)
    z, t = torch.randn(2, L, D), torch.rand(2)
    _perturbed(ref)
    torch.testing.assert_close(
        ref.velocity(z, t, y_init[:, 0], h, r), ref.average_velocity(z, t, t, y_init[:, 0], h, r)
    )
    state = ref.state_dict()
    assert "alpha" in state and any(k.startswith("net.time_embed.gap.") for k in state)
    with pytest.raises(ValueError, match="n_steps"):
        MeanFlowRefiner(L, D, None, **NET, n_steps=0)
    with pytest.raises(ValueError, match="time_dist"):
        MeanFlowRefiner(L, D, None, **NET, time_dist="beta")


def test_jvp_through_the_network_matches_finite_differences() -> None:
    # Exercises the math-SDPA path (the fused CPU kernel has no forward-mode derivative).
    torch.manual_seed(0)
    ref = _perturbed(MeanFlowRefiner(L, D, 3, **NET).double(), 0.2).train()
    y_init, h, cr = (torch.randn(3, L, k, dtype=F64) for k in (D, D, 3))
    z, v = torch.randn(3, L, D, dtype=F64), torch.randn(3, L, D, dtype=F64)
    t = torch.tensor([0.1, 0.4, 0.7], dtype=F64)
    r = t + 0.2

    def fn(zz: Tensor, rr: Tensor, tt: Tensor) -> Tensor:
        return ref.average_velocity(zz, rr, tt, y_init, h, cr)

    u, target = mean_flow_target(fn, z, r, t, v)
    eps = 1e-6
    with torch.no_grad():
        dudt = (fn(z + eps * v, r, t + eps) - fn(z - eps * v, r, t - eps)) / (2 * eps)
    torch.testing.assert_close(target, v + 0.2 * dudt, rtol=1e-5, atol=1e-6)
    # Dropout in training mode goes through the JVP too.
    drop = MeanFlowRefiner(L, D, 3, **{**NET, "dropout": 0.2}).train()
    drop.set_alpha(1.0)
    loss = drop.loss(torch.randn(3, L, D), torch.randn(3, L, D), torch.randn(3, L, D), cr.float())
    assert torch.isfinite(loss)


def test_split_loss_equals_the_full_batch_jvp_loss() -> None:
    # Rows with r = t skip the JVP; the loss must equal one JVP over the whole batch.
    torch.manual_seed(0)
    ref = _perturbed(MeanFlowRefiner(L, D, None, **NET, adaptive_p=1.0))
    ref.set_alpha(2.0)
    y, y_init, h = torch.randn(16, L, D), torch.randn(16, L, D), torch.randn(16, L, D)
    torch.manual_seed(5)
    loss = ref.loss(y, y_init, h)
    torch.manual_seed(5)
    x1 = 2.0 * (y - y_init)
    x0 = torch.randn_like(x1)
    t, r = sample_interval_times(16, 0.75, "logit_normal", 0.4, 1.0)
    path = sample_path(x1, x0, t)
    u, target = mean_flow_target(
        lambda z, rr, tt: ref.average_velocity(z, rr, tt, y_init, h, None),
        path.x_t,
        r,
        t,
        path.target_velocity,
    )
    torch.testing.assert_close(loss, adaptive_loss(u - target, 1.0, 1e-3), rtol=1e-5, atol=0)


# slow: trains for hundreds of steps (make test-all); the fast suite keeps the short checks.
@pytest.mark.slow
def test_one_step_meanflow_refiner_keeps_the_residual_spread() -> None:
    # Scaled target: +-2 on the active coordinates (std 2), 0 elsewhere. At init the M residuals
    # are the unit source noise everywhere; one-step flow matching collapses toward the mean 0.
    torch.manual_seed(0)
    res, active = train_on_two_point_residuals(
        MeanFlowRefiner(L, D, None, **NET, n_steps=1), 300, L, D
    )
    sd = res.std(dim=1)  # (B, L, D) spread over the M residuals
    assert 1.5 < sd[:, active].mean() < 2.5
    assert sd[:, ~active].mean() < 0.75  # learnt: the inactive coordinates lost their noise
    torch.manual_seed(0)
    res_flow, _ = train_on_two_point_residuals(
        FlowRefiner(L, D, None, **NET, n_steps=1), 600, L, D
    )
    assert res_flow.std(dim=1)[:, active].mean() < 1.0


def test_meanflow_builds_from_conf_trains_and_predicts(tmp_path, cache_dir) -> None:
    run = fit_conf_refiner_two_steps(tmp_path, cache_dir, "meanflow")
    cfg, dims, refiner, model, trainer = (
        run[k] for k in ("cfg", "dims", "refiner", "model", "trainer")
    )
    assert cfg.refiner.name == "meanflow" and cfg.refiner.net.equal_frac == 0.75
    assert isinstance(refiner, MeanFlowRefiner) and refiner.robot_dim == 3 * dims.n_keypoints
    assert trainer.global_step == 2 and torch.isfinite(refiner.alpha)
    loss = trainer.callback_metrics["train/loss_step"]
    assert torch.isfinite(loss)
    before = run["before"]
    assert any(not torch.equal(before[k], v) for k, v in refiner.state_dict().items())
    human, robot, J = run["human"], run["robot"], dims.n_joints
    out = model.predict(human, robot, n=3, m=4)
    assert out.shape == (1, 3, dims.t_pred, J, 3) and bool(torch.isfinite(out).all())
    assert model.predict(human, robot, n=3, m=4, agg="all").shape == (1, 12, dims.t_pred, J, 3)
