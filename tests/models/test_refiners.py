"""Refiner contract tests (docs/CONTRACTS.md) on tiny synthetic problems."""

from __future__ import annotations

import pytest
import torch

from prediflow.flow import estimate_alpha
from prediflow.models.refiners import DeterministicRefiner, FlowRefiner, GCNRefiner
from prediflow.models.refiners.gcn import node_mix

L, D, DR = 4, 6, 3
NET = dict(latent=32, depth=1, n_heads=2, ff_dim=32, dropout=0.0)
GCN = dict(hidden=16, num_stage=1, dropout=0.0)


def make(kind: str, robot_dim: int | None, **kw):
    if kind == "flow":
        return FlowRefiner(L, D, robot_dim, **{**NET, **kw})
    if kind == "det":
        return DeterministicRefiner(L, D, robot_dim, **{**NET, **kw})
    return GCNRefiner(L, D, robot_dim, **{**GCN, **kw})


def inputs(B: int, N: int, robot: bool, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    y_init = torch.randn(B, N, L, D, generator=g)
    cond_h = torch.randn(B, L, D, generator=g)
    cond_r = torch.randn(B, L, DR, generator=g) if robot else None
    return y_init, cond_h, cond_r


KINDS = ["flow", "det", "gcn"]
ROBOT = [None, DR]


@pytest.mark.parametrize("robot_dim", ROBOT)
@pytest.mark.parametrize("kind", KINDS)
def test_refine_shapes(kind, robot_dim):
    ref = make(kind, robot_dim)
    ref.set_alpha(5.0)
    y_init, cond_h, cond_r = inputs(2, 3, robot_dim is not None)
    y = torch.randn(2, L, D)
    loss = ref.loss(y, y_init[:, 0], cond_h, cond_r)
    assert loss.dim() == 0 and torch.isfinite(loss)
    loss.backward()
    ref.eval()
    m_eff = 4 if kind == "flow" else 1
    assert ref.refine(y_init, cond_h, cond_r, m=4, agg="mean").shape == (2, 3, L, D)
    assert ref.refine(y_init, cond_h, cond_r, m=4, agg="all").shape == (2, 3 * m_eff, L, D)
    res = ref.refine_residuals(y_init, cond_h, cond_r, m=4)
    assert res.shape == (2, 3, m_eff, L, D)
    assert not res.requires_grad


@pytest.mark.parametrize("kind", KINDS)
def test_argument_errors(kind):
    ref = make(kind, DR)
    ref.set_alpha(1.0)
    ref.eval()
    y_init, cond_h, cond_r = inputs(2, 3, robot=True)
    for m in (0, -1, 1.5):
        with pytest.raises(ValueError):
            ref.refine(y_init, cond_h, cond_r, m=m)
    with pytest.raises(ValueError):
        ref.refine(y_init, cond_h, cond_r, m=2, agg="median")
    with pytest.raises(ValueError, match="needs cond_r"):
        ref.refine(y_init, cond_h, None, m=2)
    with pytest.raises(ValueError, match="needs cond_r"):
        ref.loss(y_init[:, 0], y_init[:, 0], cond_h, None)
    with pytest.raises(ValueError):
        ref.refine(y_init[..., :5], cond_h, cond_r, m=2)
    with pytest.raises(ValueError):
        ref.refine(y_init, cond_h, cond_r[:, :, :2], m=2)
    plain = make(kind, None)
    plain.set_alpha(1.0)
    with pytest.raises(ValueError, match="robot_dim=None"):
        plain.refine(y_init, cond_h, cond_r, m=2)
    with pytest.raises(ValueError, match="robot_dim=None"):
        plain.loss(y_init[:, 0], y_init[:, 0], cond_h, cond_r)


@pytest.mark.parametrize("kind", KINDS)
def test_alpha_must_be_set_and_round_trips_through_state_dict(kind):
    ref = make(kind, None)
    y_init, cond_h, _ = inputs(2, 1, robot=False)
    with pytest.raises(RuntimeError, match="alpha was never set"):
        ref.loss(y_init[:, 0], y_init[:, 0], cond_h)
    with pytest.raises(RuntimeError, match="alpha was never set"):
        ref.refine(y_init, cond_h, None, m=1)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            ref.set_alpha(bad)
    ref.set_alpha(12.5)
    state = ref.state_dict()
    assert state["alpha"].item() == 12.5
    fresh = make(kind, None)
    assert torch.isnan(fresh.alpha)
    fresh.load_state_dict(state)
    assert fresh.alpha.item() == 12.5


@pytest.mark.parametrize("n_steps,solver", [(1, "euler"), (3, "midpoint")])
@pytest.mark.parametrize("robot_dim", ROBOT)
def test_flow_at_init_returns_scaled_source_noise(robot_dim, n_steps, solver):
    # Zero output head => u = 0 => Y_1 = Y_0 for any solver => residuals = Y_0 / alpha, with the
    # noise drawn as one (B N M, L, D) tensor whose M draws per coarse prediction are contiguous.
    torch.manual_seed(0)
    ref = make("flow", robot_dim, n_steps=n_steps, solver=solver).eval()
    ref.set_alpha(4.0)
    B, N, M = 2, 3, 5
    y_init, cond_h, cond_r = inputs(B, N, robot_dim is not None)
    res = ref.refine_residuals(
        y_init, cond_h, cond_r, M, generator=torch.Generator().manual_seed(7)
    )
    noise = torch.randn(B * N * M, L, D, generator=torch.Generator().manual_seed(7))
    torch.testing.assert_close(res, noise.view(B, N, M, L, D) / 4.0)
    out = ref.refine(y_init, cond_h, cond_r, M, "mean", torch.Generator().manual_seed(7))
    torch.testing.assert_close(out, y_init + res.mean(dim=2))
    out = ref.refine(y_init, cond_h, cond_r, M, "all", torch.Generator().manual_seed(7))
    torch.testing.assert_close(out, (y_init[:, :, None] + res).reshape(B, N * M, L, D))


def test_flow_loss_formula_at_init():
    # u = 0 at init, so the loss is mean (alpha dY - Y_0)^2 whatever t is.
    ref = make("flow", None)
    ref.set_alpha(3.0)
    y_init, cond_h, _ = inputs(4, 1, robot=False)
    y = torch.randn(4, L, D)
    torch.manual_seed(11)
    loss = ref.loss(y, y_init[:, 0], cond_h)
    torch.manual_seed(11)
    x1 = 3.0 * (y - y_init[:, 0])
    want = (x1 - torch.randn_like(x1)).pow(2).mean()
    torch.testing.assert_close(loss, want)


def test_flow_refine_is_reproducible_with_a_generator():
    ref = make("flow", DR).eval()
    ref.set_alpha(2.0)
    args = inputs(1, 2, robot=True)
    a = ref.refine(*args, m=3, agg="all", generator=torch.Generator().manual_seed(1))
    b = ref.refine(*args, m=3, agg="all", generator=torch.Generator().manual_seed(1))
    c = ref.refine(*args, m=3, agg="all", generator=torch.Generator().manual_seed(2))
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize("robot_dim", ROBOT)
@pytest.mark.parametrize("kind", ["det", "gcn"])
def test_regression_refiners_are_identity_at_init_and_ignore_m(kind, robot_dim):
    ref = make(kind, robot_dim).eval()
    ref.set_alpha(2.0)
    y_init, cond_h, cond_r = inputs(2, 3, robot_dim is not None)
    for agg in ("mean", "all"):
        assert torch.equal(ref.refine(y_init, cond_h, cond_r, m=7, agg=agg), y_init)


@pytest.mark.parametrize("kind", ["det", "gcn"])
def test_regression_refiners_batch_windows_independently(kind):
    torch.manual_seed(0)
    ref = make(kind, DR)
    ref.set_alpha(1.0)
    with torch.no_grad():  # move away from the zero init so the check is not trivial
        for p in ref.parameters():
            p.add_(0.1 * torch.randn_like(p))
    ref.eval()
    y_init, cond_h, cond_r = inputs(3, 2, robot=True)
    full = ref.refine(y_init, cond_h, cond_r, m=1)
    one = ref.refine(y_init[1:2], cond_h[1:2], cond_r[1:2], m=1)
    torch.testing.assert_close(full[1:2], one)
    assert not torch.allclose(full, y_init)


# ----------------------------------------------------------------------------------- training
def toy_batch(B: int, g: torch.Generator, w: torch.Tensor, from_robot: bool):
    """Residual is a fixed linear function of the history (or robot) condition: dY = 0.05 c W."""
    y_init = torch.randn(B, L, D, generator=g)
    cond_h = torch.randn(B, L, D, generator=g)
    cond_r = torch.randn(B, L, DR, generator=g)
    src = cond_r if from_robot else cond_h
    return y_init + 0.05 * (src @ w), y_init, cond_h, cond_r


def train(ref, steps: int, from_robot: bool = False, lr: float = 2e-3):
    g = torch.Generator().manual_seed(1)
    w = torch.randn(DR if from_robot else D, D, generator=g)
    y, y_init, _, _ = toy_batch(2048, g, w, from_robot)
    ref.set_alpha(estimate_alpha(y - y_init))
    opt = torch.optim.Adam(ref.parameters(), lr)
    losses = []
    for _ in range(steps):
        y, y_init, cond_h, cond_r = toy_batch(128, g, w, from_robot)
        loss = ref.loss(y, y_init, cond_h, cond_r if ref.robot_dim else None)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    ref.eval()
    return losses, toy_batch(64, g, w, from_robot)


def rel_err(pred, y, y_init):
    return ((pred - y).norm() / (y_init - y).norm()).item()


@pytest.mark.parametrize("kind", ["det", "gcn"])
def test_regression_refiners_learn_toy_residual(kind):
    torch.manual_seed(0)
    losses, _ = train(make(kind, None), 300)
    assert sum(losses[-10:]) / 10 < 0.4 * losses[0]


# slow: trains for hundreds of steps (make test-all); the fast suite keeps the short checks.
@pytest.mark.slow
def test_one_step_flow_recovers_conditional_mean():
    # dY | c = 0.05 c W is deterministic, so one Euler step from t=0 returns E[alpha dY | c]
    # (the flow_matching optimum; see FlowRefiner's docstring) and the mean residual is dY.
    torch.manual_seed(0)
    ref = make("flow", None, n_steps=1)
    losses, (y, y_init, cond_h, _) = train(ref, 1200)
    assert sum(losses[-20:]) / 20 < 0.3 * sum(losses[:20]) / 20
    out = ref.refine(
        y_init[:, None], cond_h, None, m=16, generator=torch.Generator().manual_seed(0)
    )
    assert rel_err(out[:, 0], y, y_init) < 0.4  # at init it is ~1 (the mean residual is ~0)
    # The one-step refiner collapses toward the conditional mean: spread over M << noise / alpha.
    res = ref.refine_residuals(y_init[:, None], cond_h, None, m=16)
    assert res.std(dim=2).mean() * ref.alpha < 0.5


def test_robot_condition_reaches_the_network_through_adaln():
    # The residual depends on cond_r only: the robot-conditioned refiner learns it, the
    # unconditioned one cannot do better than predicting ~0 (loss ~ 1 = var(alpha dY)).
    torch.manual_seed(0)
    with_robot, _ = train(make("det", DR), 300, from_robot=True)
    torch.manual_seed(0)
    without, _ = train(make("det", None), 300, from_robot=True)
    assert sum(with_robot[-10:]) / 10 < 0.4 * with_robot[0]
    assert sum(without[-10:]) / 10 > 0.8


def test_data_parameterised_flow_one_step_returns_its_x1_prediction() -> None:
    from prediflow.models.refiners import FlowRefiner

    torch.manual_seed(0)
    ref = FlowRefiner(
        4, 6, None, latent=16, depth=1, n_heads=2, ff_dim=16, dropout=0.0, param="data"
    ).eval()
    ref.set_alpha(2.0)
    y_t = torch.randn(3, 4, 6)
    t0 = torch.zeros(3)
    y_init, cond_h = torch.randn(3, 4, 6), torch.randn(3, 4, 6)
    x1_hat = ref.net(y_t, y_init, cond_h, None, t0)
    # one Euler step from t = 0: Y_0 + u(Y_0, 0) = x1_hat exactly
    assert torch.allclose(y_t + ref.velocity(y_t, t0, y_init, cond_h, None), x1_hat, atol=1e-6)
    with pytest.raises(ValueError, match="param"):
        FlowRefiner(4, 6, None, latent=16, depth=1, param="score")


def test_the_gcn_node_mix_is_the_adjacency_product_of_every_row_with_its_gradients() -> None:
    g = torch.Generator().manual_seed(0)
    a = torch.randn(7, 7, generator=g, requires_grad=True)
    h = torch.randn(5, 7, 3, generator=g, requires_grad=True)
    out = node_mix(a, h)
    ref = torch.stack([a @ h[b] for b in range(5)])  # (B, n, F), row by row
    assert out.shape == (5, 7, 3) and torch.allclose(out, ref, atol=1e-6)
    w = torch.randn(5, 7, 3, generator=g)
    ga, gh = torch.autograd.grad((out * w).sum(), (a, h))
    ra, rh = torch.autograd.grad((ref * w).sum(), (a, h))
    assert torch.allclose(ga, ra, atol=1e-5) and torch.allclose(gh, rh, atol=1e-5)
