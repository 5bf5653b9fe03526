"""Unit tests for the shared network blocks (time embedding, AdaLN, SE-Transformer)."""

from __future__ import annotations

import copy

import pytest
import torch

from prediflow.models.nn import (
    AdaLNModulation,
    SEBlock,
    SETransformer,
    TimestepEmbedding,
    TokenSE,
    modulate,
    sinusoidal_embedding,
)


def test_sinusoid_is_cos_then_sin():
    t = torch.tensor([0.0, 2.0])
    emb = sinusoidal_embedding(t, 8, max_period=10000.0)
    freqs = torch.exp(-torch.log(torch.tensor(10000.0)) * torch.arange(4) / 4)
    torch.testing.assert_close(emb[1, :4], torch.cos(2.0 * freqs))
    torch.testing.assert_close(emb[1, 4:], torch.sin(2.0 * freqs))
    torch.testing.assert_close(emb[0], torch.cat([torch.ones(4), torch.zeros(4)]))
    assert sinusoidal_embedding(t, 7).shape == (2, 7)


def test_t_scale_separates_nearby_flow_times():
    t = torch.tensor([0.0, 0.01])
    raw = sinusoidal_embedding(t, 32)
    scaled = sinusoidal_embedding(t * 1000.0, 32)
    # Without t_scale the two times are nearly identical; with t_scale=1000 they are not.
    assert (raw[0] - raw[1]).norm() < 0.02
    assert (scaled[0] - scaled[1]).norm() > 1.0
    torch.manual_seed(0)
    emb = TimestepEmbedding(32, t_scale=1000.0)
    out = emb(t)
    assert out.shape == (2, 32)
    assert (out[0] - out[1]).abs().max() > 1e-2


def test_timestep_embedding_accepts_int_steps():
    emb = TimestepEmbedding(16)
    assert emb(torch.tensor([0, 5, 999])).shape == (3, 16)


def test_modulate_formula():
    x = torch.randn(2, 3, 4)
    shift, scale = torch.randn(2, 4), torch.randn(2, 4)
    want = x * (1 + scale[:, None, :]) + shift[:, None, :]
    torch.testing.assert_close(modulate(x, shift, scale), want)


def test_adaln_modulation_is_zero_at_init():
    mod = AdaLNModulation(5, 8, 6)
    chunks = mod(torch.randn(3, 5))
    assert len(chunks) == 6
    for c in chunks:
        assert c.shape == (3, 8)
        assert torch.equal(c, torch.zeros_like(c))


def test_token_se_uses_real_token_count():
    se = TokenSE(23, reduction=4)
    assert se.fc1.in_features == 23 and se.fc1.out_features == 5
    assert se.fc2.out_features == 23
    assert se.fc1.bias is None and se.fc2.bias is None
    x = torch.randn(2, 23, 16)
    out = se(x)
    w = out / x
    # One weight per token, shared by all channels, in (0, 1).
    torch.testing.assert_close(w, w[:, :, :1].expand_as(w))
    assert (w > 0).all() and (w < 1).all()
    with pytest.raises(ValueError):
        se(torch.randn(2, 21, 16))


def test_plain_block_ffn_zero_init():
    blk = SEBlock(6, 16, 2, 32, 0.0)
    assert torch.equal(blk.ff[-1].weight, torch.zeros_like(blk.ff[-1].weight))
    with pytest.raises(ValueError):
        blk(torch.randn(2, 6, 16), torch.randn(2, 4))


def test_adaln_block_is_x_plus_se_at_init_and_cond_matters_after_a_step():
    torch.manual_seed(0)
    blk = SEBlock(6, 16, 2, 32, 0.0, cond_dim=8)
    x, c1, c2 = torch.randn(4, 6, 16), torch.randn(4, 8), torch.randn(4, 8)
    want = x + blk.se(x)
    torch.testing.assert_close(blk(x, c1), want)
    torch.testing.assert_close(blk(x, c2), want)
    with pytest.raises(ValueError):
        blk(x)
    opt = torch.optim.SGD(blk.parameters(), lr=0.1)
    for _ in range(2):  # step 1 moves the gates, step 2 the branches behind them
        opt.zero_grad()
        (blk(x, c1) - torch.randn(4, 6, 16)).pow(2).mean().backward()
        opt.step()
    assert not torch.allclose(blk(x, c1), blk(x, c2))
    assert blk.ff[-1].weight.grad.abs().sum() > 0  # the FFN is not stuck behind a zero gate


@pytest.mark.parametrize("cond_dim", [None, 8])
def test_se_transformer_shapes_and_layout(cond_dim):
    net = SETransformer(
        n_tokens=7, dim=16, depth=3, n_heads=2, ff_dim=32, dropout=0.1, cond_dim=cond_dim
    )
    assert len(net.in_blocks) == 1 and len(net.out_blocks) == 1
    cond = None if cond_dim is None else torch.randn(2, cond_dim)
    assert net(torch.randn(2, 7, 16), cond).shape == (2, 7, 16)
    deep = SETransformer(7, 16, 7, n_heads=2, ff_dim=32)
    assert (len(deep.in_blocks), len(deep.out_blocks), len(deep.skip_linears)) == (3, 3, 3)
    assert deep.skip_linears[0].in_features == 32


def test_se_transformer_rejects_even_depth_and_wrong_tokens():
    with pytest.raises(ValueError):
        SETransformer(7, 16, 4, n_heads=2)
    net = SETransformer(7, 16, 1, n_heads=2, ff_dim=32)
    with pytest.raises(ValueError):
        net(torch.randn(2, 8, 16))


def test_se_transformer_adaln_identity_at_init_ignores_cond():
    torch.manual_seed(0)
    net = SETransformer(5, 16, 3, n_heads=2, ff_dim=32, dropout=0.0, cond_dim=4)
    x = torch.randn(3, 5, 16)
    torch.testing.assert_close(net(x, torch.randn(3, 4)), net(x, torch.randn(3, 4)))


def test_ema_warmup_forgets_the_init_after_one_step() -> None:
    from prediflow.optim import ema_decay_at, ema_update

    assert ema_decay_at(0, 0.999, 10.0) == pytest.approx(0.1)
    assert ema_decay_at(10_000, 0.999, 10.0) == 0.999
    assert ema_decay_at(5, 0.999, 0.0) == 0.999
    init, trained = torch.nn.Linear(3, 3), torch.nn.Linear(3, 3)
    for warmup, bound in ((10.0, 0.2), (0.0, None)):
        ema = copy.deepcopy(init)
        ema_update(ema, trained, ema_decay_at(0, 0.999, warmup))
        with torch.no_grad():
            diff = (ema.weight - trained.weight).norm() / (init.weight - trained.weight).norm()
        gap = float(diff)
        if bound is None:
            assert gap > 0.99  # without warm-up the EMA is still the init
        else:
            assert gap == pytest.approx(0.1, rel=1e-4) and gap < bound


def test_reestimate_batchnorm_gives_the_cumulative_statistics_and_restores_modes() -> None:
    from prediflow.optim import reestimate_batchnorm

    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4), torch.nn.Dropout(0.5)
    )
    net.train()
    net[1].momentum = 0.3
    batches = [torch.randn(8, 3) * (i + 1) for i in range(3)]
    assert reestimate_batchnorm(net, net, batches) == 1
    with torch.no_grad():
        acts = [net[0](b) for b in batches]
    # equal batch sizes: the cumulative average of the batch means and unbiased variances
    torch.testing.assert_close(net[1].running_mean, torch.cat(acts).mean(0))
    torch.testing.assert_close(net[1].running_var, torch.stack([a.var(0) for a in acts]).mean(0))
    assert net.training and net[2].training and net[1].momentum == 0.3
    # dropout was off while the statistics were taken: the same batches give the same numbers
    again = torch.nn.Sequential(*[copy.deepcopy(m) for m in net])
    reestimate_batchnorm(again, again, batches)
    torch.testing.assert_close(again[1].running_var, net[1].running_var)
    assert reestimate_batchnorm(torch.nn.Linear(3, 3), lambda x: x, batches) == 0
    assert reestimate_batchnorm(net, net, []) == 0


def test_the_gcn_refiners_ema_validates_with_statistics_of_its_own_weights(tmp_path) -> None:
    """An EMA GCN refiner (BatchNorm) gets its running statistics re-estimated for the EMA
    weights before validation, on the last training batches' refiner inputs."""
    from hydra.utils import instantiate

    from prediflow.lit.refiner_module import RefinerModule
    from prediflow.models.build import build_predictor_net, build_refiner_net, dims_of
    from prediflow.models.predictors.base import FrozenPredictor
    from prediflow.pipeline import PrediFlow
    from prediflow.tasks.common import setup_data
    from tests.helpers import compose_cfg, tiny_overrides

    cfg = compose_cfg("train", [*tiny_overrides(tmp_path, tmp_path / "cache"), "refiner=gcn"])
    dm = setup_data(cfg)
    dims = dims_of(dm)
    net = build_refiner_net(cfg.refiner, dims, robot_cond=True)
    predictor = FrozenPredictor(build_predictor_net(cfg.predictor, dims))
    model = PrediFlow(predictor, net, dims.t_obs, dims.t_pred, dims.n_dct, True)
    module = RefinerModule(model, lr=1e-2, ema_decay=0.5, bn_batches=2, val_n=2, val_m=2)
    module.set_alpha(1.0)
    trainer = instantiate(
        cfg.trainer, logger=False, max_steps=3, limit_val_batches=0, enable_checkpointing=False
    )
    trainer.fit(module, datamodule=dm)
    assert len(module._bn_inputs) == 2  # the last two batches
    first = next(m for m in module.ema.modules() if isinstance(m, torch.nn.BatchNorm1d))
    live = next(m for m in net.modules() if isinstance(m, torch.nn.BatchNorm1d))
    torch.testing.assert_close(first.running_mean, live.running_mean)  # copied by ema_update
    seen: list[torch.Tensor] = []
    probe = copy.deepcopy(module.ema).eval()
    bn = next(m for m in probe.modules() if isinstance(m, torch.nn.BatchNorm1d))
    bn.register_forward_pre_hook(lambda _m, args: seen.append(args[0].detach().clone()))
    with torch.no_grad():
        for inputs in module._bn_inputs:
            probe.loss(*inputs)
    module.on_validation_epoch_start()
    # the first BatchNorm's input does not depend on any BatchNorm statistics
    want = torch.stack([x.mean(0) for x in seen]).mean(0)
    torch.testing.assert_close(first.running_mean, want)
    assert not torch.allclose(first.running_mean, live.running_mean)
    with pytest.raises(ValueError, match="bn_batches"):
        RefinerModule(model, ema_decay=0.5, bn_batches=-1)
