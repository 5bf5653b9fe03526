"""Inference fast paths (issue #17): shared per-coarse-prediction work, bfloat16, compile.

* The flow refiner's shared path (condition tokens and robot AdaLN vectors computed once per
  coarse prediction, broadcast to its M residuals) matches the original path, where every one
  of the N M rows recomputes them, to float32 rounding (<= 1e-5, random perturbed weights).
* The training forward is bit-for-bit the network as it was before the fast path (a literal
  copy of the old forward below), gradients included.
* ``PrediFlow.to_inference(dtype=torch.bfloat16)`` casts the networks once, keeps the rest in
  float32, and stays within the parity bound of docs/performance.md.
"""

from __future__ import annotations

import copy

import pytest
import torch
from torch import Tensor

from prediflow.models.nn import TimestepEmbedding
from prediflow.models.nn.se_transformer import SETransformer
from prediflow.models.predictors import SwiftDiff
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.models.refiners import DeterministicRefiner, FlowRefiner, GCNRefiner
from prediflow.models.refiners.base import InteractionSETransformerNet
from prediflow.models.refiners.meanflow import MeanFlowRefiner
from prediflow.pipeline import PrediFlow

L, D, DR = 5, 6, 3
NET = dict(latent=32, depth=3, n_heads=2, ff_dim=32, dropout=0.0)


def perturb(module: torch.nn.Module, scale: float = 0.1, seed: int = 0) -> torch.nn.Module:
    """Add seeded noise to every weight, so no zero-initialised head makes a branch trivial."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g))
    return module


def inputs(B: int, N: int, robot: bool, seed: int = 0) -> tuple[Tensor, Tensor, Tensor | None]:
    g = torch.Generator().manual_seed(seed)
    y_init = torch.randn(B, N, L, D, generator=g)
    cond_h = torch.randn(B, L, D, generator=g)
    return y_init, cond_h, torch.randn(B, L, DR, generator=g) if robot else None


# --------------------------------------------------------------------- shared = original path
def assert_shared_matches_original(ref: torch.nn.Module, robot: bool) -> None:
    """``ref`` (eval, alpha set) gives the same residuals with and without shared conditions,
    and they are not just the coarse predictions."""
    y_init, cond_h, cond_r = inputs(2, 3, robot)
    fast = ref.refine(y_init, cond_h, cond_r, 4, "all", torch.Generator().manual_seed(1))
    ref.share_conditions = False
    slow = ref.refine(y_init, cond_h, cond_r, 4, "all", torch.Generator().manual_seed(1))
    assert (fast - slow).abs().max() <= 1e-5
    assert (slow - y_init.repeat_interleave(4, dim=1)).abs().max() > 0.1  # not trivial


@pytest.mark.parametrize("robot", [False, True])
@pytest.mark.parametrize("param", ["velocity", "data"])
@pytest.mark.parametrize("n_steps,solver", [(1, "euler"), (2, "midpoint")])
def test_flow_shared_path_matches_the_original_path(robot, param, n_steps, solver) -> None:
    ref = FlowRefiner(
        L, D, DR if robot else None, n_steps=n_steps, solver=solver, param=param, **NET
    )
    perturb(ref).eval().set_alpha(2.0)
    assert_shared_matches_original(ref, robot)


def test_shared_inputs_are_computed_once_per_coarse_prediction() -> None:
    ref = perturb(FlowRefiner(L, D, DR, **NET)).eval()
    ref.set_alpha(1.0)
    y_init, cond_h, cond_r = inputs(2, 3, robot=True)
    calls: list[int] = []
    hook = ref.net.robot_embed.register_forward_hook(lambda m, a, o: calls.append(a[0].shape[0]))
    ref.refine(y_init, cond_h, cond_r, m=7)
    hook.remove()
    assert calls == [2 * 3]  # B N rows, not B N M


@pytest.mark.parametrize("robot", [False, True])
@pytest.mark.parametrize("n_steps", [1, 2])
def test_meanflow_shared_path_matches_the_original_path(robot, n_steps) -> None:
    ref = perturb(MeanFlowRefiner(L, D, DR if robot else None, n_steps=n_steps, **NET)).eval()
    ref.set_alpha(2.0)
    assert_shared_matches_original(ref, robot)


def test_meanflow_one_step_uses_the_interval_time() -> None:
    # One step is Y_0 + u(Y_0, r=1, t=0), not the instantaneous velocity u(Y_0, 0, 0).
    ref = perturb(MeanFlowRefiner(L, D, DR, n_steps=1, **NET)).eval()
    ref.set_alpha(1.0)
    y_init, cond_h, cond_r = inputs(1, 2, robot=True)
    x0 = torch.randn(2 * 3, L, D, generator=torch.Generator().manual_seed(5))
    flat_y, rows = y_init.reshape(2, L, D), torch.arange(2).repeat_interleave(3)
    got = ref.residuals_from_noise(
        flat_y, cond_h.expand(2, L, D), cond_r.expand(2, L, DR), x0, ref.alpha
    )
    zero, one = torch.zeros(6), torch.ones(6)
    u = ref.average_velocity(
        x0, one, zero, flat_y[rows], cond_h.expand(6, L, D), cond_r.expand(6, L, DR)
    )
    assert torch.allclose(got.reshape(6, L, D), x0 + u, atol=1e-5)
    inst = ref.velocity(x0, zero, flat_y[rows], cond_h.expand(6, L, D), cond_r.expand(6, L, DR))
    assert (u - inst).abs().max() > 1e-3  # the two differ for a perturbed net


def test_meanflow_refiner_still_refines() -> None:
    ref = perturb(MeanFlowRefiner(L, D, DR, n_steps=2, **NET)).eval()
    ref.set_alpha(2.0)
    y_init, cond_h, cond_r = inputs(2, 3, robot=True)
    a = ref.refine(y_init, cond_h, cond_r, 4, "all", torch.Generator().manual_seed(3))
    b = ref.refine(y_init, cond_h, cond_r, 4, "all", torch.Generator().manual_seed(3))
    assert a.shape == (2, 12, L, D) and torch.isfinite(a).all() and torch.equal(a, b)


@pytest.mark.parametrize("kind", ["det", "gcn"])
def test_regression_refiners_have_no_m_work_to_share(kind) -> None:
    # det and gcn compute one residual per coarse prediction already (M is ignored).
    if kind == "det":
        ref = DeterministicRefiner(L, D, DR, **NET)
    else:
        ref = GCNRefiner(L, D, DR, hidden=16, num_stage=1, dropout=0.0)
    perturb(ref).eval().set_alpha(2.0)
    y_init, cond_h, cond_r = inputs(2, 3, robot=True)
    out = ref.refine(y_init, cond_h, cond_r, m=5)
    flat = y_init.reshape(6, L, D)
    direct = ref.predict_scaled_residual(
        flat, cond_h.repeat_interleave(3, 0), cond_r.repeat_interleave(3, 0)
    )
    torch.testing.assert_close(out, y_init + (direct / 2.0).view(2, 3, L, D), rtol=0, atol=1e-6)


# ------------------------------------------------------------ the training path is unchanged
def _old_block(blk, x: Tensor, cond: Tensor) -> Tensor:
    """``SEBlock.forward`` with a condition as it was before issue #17."""
    x = x + blk.se(x)
    shift_a, scale_a, gate_a, shift_f, scale_f, gate_f = blk.adaln(cond)
    h = blk.norm_attn(x) * (1 + scale_a[:, None]) + shift_a[:, None]
    x = x + gate_a[:, None] * blk.attn(h)
    h = blk.norm_ff(x) * (1 + scale_f[:, None]) + shift_f[:, None]
    return x + gate_f[:, None] * blk.ff(h)


def _old_forward(net: InteractionSETransformerNet, y_tok, y_init, cond_h, cond_r, t) -> Tensor:
    """``InteractionSETransformerNet.forward`` as it was before issue #17 (robot, time)."""
    B = y_tok.shape[0]
    emb_t = net.time_embed(t)
    c_h = net.hist_embed(cond_h.reshape(B, -1)) + emb_t
    c_init = net.init_embed(y_init.reshape(B, -1)) + emb_t
    tokens = torch.cat([c_h[:, None], c_init[:, None], net.coeff_embed(y_tok)], dim=1)
    tokens = tokens + net.pos_embed[None]
    c_r = net.robot_embed(cond_r.reshape(B, -1))
    tr: SETransformer = net.transformer
    skips, x = [], tokens
    for blk in tr.in_blocks:
        x = _old_block(blk, x, c_r)
        skips.append(x)
    x = _old_block(tr.mid_block, x, c_r)
    for blk, lin in zip(tr.out_blocks, tr.skip_linears, strict=True):
        x = _old_block(blk, lin(torch.cat([x, skips.pop()], dim=-1)), c_r)
    return net.head(x[:, 2:])


def test_training_forward_and_gradients_are_bitwise_the_old_ones() -> None:
    ref = perturb(FlowRefiner(L, D, DR, **{**NET, "dropout": 0.0}))
    net = ref.net
    g = torch.Generator().manual_seed(5)
    y_tok, y_init, cond_h = (torch.randn(8, L, D, generator=g) for _ in range(3))
    cond_r, t = torch.randn(8, L, DR, generator=g), torch.rand(8, generator=g)
    new = net(y_tok, y_init, cond_h, cond_r, t)
    new.square().sum().backward()
    grads_new = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    old = _old_forward(net, y_tok, y_init, cond_h, cond_r, t)
    old.square().sum().backward()
    assert torch.equal(new, old)
    assert all(torch.equal(a, p.grad) for a, p in zip(grads_new, net.parameters(), strict=True))


def test_flow_loss_is_unchanged_for_a_seed() -> None:
    ref = perturb(FlowRefiner(L, D, DR, grid_frac=0.5, **NET))
    ref.set_alpha(3.0)
    y_init, cond_h, cond_r = inputs(6, 1, robot=True)
    y = torch.randn(6, L, D, generator=torch.Generator().manual_seed(2))
    torch.manual_seed(11)
    loss = ref.loss(y, y_init[:, 0], cond_h, cond_r)
    torch.manual_seed(11)  # the loss's draws, in its order: the noise, then the times
    x1 = 3.0 * (y - y_init[:, 0])
    x0 = torch.randn_like(x1)
    from prediflow.flow import sample_path, sample_times, solver_times

    t = sample_times(6, solver_times(1, "euler"), 0.5, dtype=x1.dtype)
    path = sample_path(x1, x0, t)
    u = _old_forward(ref.net, path.x_t, y_init[:, 0], cond_h, cond_r, t)
    assert torch.equal(loss, (u - path.target_velocity).pow(2).mean())


# --------------------------------------------------------------------------- bfloat16 casts
def _pipeline(seed: int = 0) -> PrediFlow:
    torch.manual_seed(seed)
    pred = perturb(SwiftDiff(4, 6, 2, L, latent=16, depth=1, dropout=0.0), 0.05, seed)
    ref = perturb(FlowRefiner(L, 6, 6, **NET), 0.1, seed + 1)
    ref.set_alpha(4.0)
    return PrediFlow(FrozenPredictor(pred), ref, 4, 6, L, robot_cond=True).eval()


def _obs(seed: int = 0) -> tuple[Tensor, Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(1, 4, 2, 3, generator=g), torch.randn(1, 4, 2, 3, generator=g)


def test_to_inference_bfloat16_casts_the_networks_once_and_keeps_float32_around_them() -> None:
    model = _pipeline()
    human, robot = _obs()
    want = model.predict(human, robot, n=8, m=4, generator=torch.Generator().manual_seed(0))
    fast = copy.deepcopy(model).to_inference(dtype=torch.bfloat16)
    nets = fast.networks()
    assert all(next(n.parameters()).dtype == torch.bfloat16 for n in nets.values())
    assert fast.dct.dtype == torch.float32 and fast.refiner.alpha.dtype == torch.float32
    assert fast.as_input(human, "human").dtype == torch.float32
    got = fast.predict(human, robot, n=8, m=4, generator=torch.Generator().manual_seed(0))
    assert got.dtype == torch.float32 and got.is_inference()
    # Parity (docs/performance.md): mean |bf16 - fp32| over the samples' spread; 0.05 % here,
    # about 1 % at size=cpu and size=paper (whose untrained samples are less spread).
    assert (got - want).abs().mean() <= 0.01 * want.std(dim=1).mean()
    again = fast.to_inference(dtype=torch.bfloat16)  # idempotent: no second cast hook
    same = again.predict(human, robot, n=8, m=4, generator=torch.Generator().manual_seed(0))
    assert torch.equal(same, got)
    assert model.networks()["refiner"].head.weight.dtype == torch.float32  # the copy was cast


def test_to_inference_can_keep_the_predictor_in_float32() -> None:
    model = _pipeline()
    human, robot = _obs()
    want = model.predict(human, robot, n=8, m=4, generator=torch.Generator().manual_seed(0))
    fast = copy.deepcopy(model).to_inference(dtype=torch.bfloat16, parts=("refiner",))
    nets = fast.networks()
    assert next(nets["predictor"].parameters()).dtype == torch.float32
    assert next(nets["refiner"].parameters()).dtype == torch.bfloat16
    got = fast.predict(human, robot, n=8, m=4, generator=torch.Generator().manual_seed(0))
    assert (got - want).abs().mean() <= 0.01 * want.std(dim=1).mean()
    with pytest.raises(ValueError, match="parts"):
        fast.to_inference(dtype=torch.bfloat16, parts=("gcn",))


def test_bfloat16_time_embedding_keeps_its_phases() -> None:
    # t = 0.7 with t_scale 1000 is a 700 rad phase: bf16 phases would be off by ~1 rad.
    emb = perturb(TimestepEmbedding(16, t_scale=1000.0))
    t = torch.tensor([0.0, 0.3, 0.7])
    want = emb(t)
    got = copy.deepcopy(emb).to(torch.bfloat16)(t)
    assert got.dtype == torch.bfloat16
    assert (got.float() - want).abs().max() <= 0.05 * want.abs().max()


def test_to_inference_refuses_a_non_float_dtype() -> None:
    with pytest.raises(ValueError, match="floating-point"):
        _pipeline().to_inference(dtype=torch.int8)


@pytest.mark.slow
def test_compiled_pipeline_matches_eager_after_warm_up() -> None:
    model = _pipeline()
    human, robot = _obs()
    want = model.predict(human, robot, n=4, m=3, generator=torch.Generator().manual_seed(0))
    model.to_inference(compile=True)
    assert len(model.warm_up(4, 3, calls=2)) == 2
    got = model.predict(human, robot, n=4, m=3, generator=torch.Generator().manual_seed(0))
    assert (got - want).abs().max() <= 1e-5
