"""Energy-score refiner (issue #15): the score by hand, its propriety, a one-step spread."""

from __future__ import annotations

import pytest
import torch

from prediflow.models.refiners import EnergyRefiner, FlowRefiner
from prediflow.models.refiners.energy import fair_energy_score
from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import train_on_two_point_residuals

L, D = 4, 6
NET = dict(latent=32, depth=1, n_heads=2, ff_dim=32, dropout=0.0)


def test_fair_energy_score_by_hand() -> None:
    # 1-D: draws 0 and 2, truth 1: accuracy (1 + 1) / 2 = 1, spread (2 + 2) / (2 * 2 * 1) = 1.
    assert fair_energy_score(torch.tensor([[[0.0], [2.0]]]), torch.tensor([[1.0]])) == 0.0
    # 2-D, k = 3: draws (0,0), (3,4), (0,4); truth (0,0).
    draws = torch.tensor([[[0.0, 0.0], [3.0, 4.0], [0.0, 4.0]]])
    accuracy = (0 + 5 + 4) / 3
    spread = 2 * (5 + 4 + 3) / (2 * 3 * 2)
    got = fair_energy_score(draws, torch.zeros(1, 2))
    assert torch.isclose(got, torch.tensor(accuracy - spread))
    with pytest.raises(ValueError, match="k >= 2"):
        fair_energy_score(draws[:, :1], torch.zeros(1, 2))
    with pytest.raises(ValueError, match="draws"):
        fair_energy_score(draws[0], torch.zeros(1, 2))


def test_fair_energy_score_is_lowest_for_the_true_spread() -> None:
    # Truth ~ N(0, I_3); draws ~ N(0, s^2 I_3): the expected score is lowest at s = 1.
    g = torch.Generator().manual_seed(0)
    truth = torch.randn(20000, 3, generator=g)
    scores = {}
    for s in (0.5, 0.8, 1.0, 1.25, 2.0):
        draws = s * torch.randn(20000, 4, 3, generator=g)
        scores[s] = float(fair_energy_score(draws, truth))
    assert min(scores, key=scores.get) == 1.0, scores
    assert scores[0.5] > scores[1.0] + 0.03 and scores[2.0] > scores[1.0] + 0.03


def test_gradients_flow_and_no_nan_when_draws_coincide() -> None:
    draws = torch.zeros(2, 3, 5, requires_grad=True)  # identical draws: pair norms at 0 excluded
    fair_energy_score(draws, torch.ones(2, 5)).backward()
    assert torch.isfinite(draws.grad).all() and draws.grad.abs().sum() > 0


def test_init_shapes_and_noise_mapping() -> None:
    ref = EnergyRefiner(L, D, 3, **NET)
    ref.set_alpha(2.0)
    y_init, h, r = torch.randn(2, 5, L, D), torch.randn(2, L, D), torch.randn(2, L, 3)
    out = ref.refine(y_init, h, r, m=3, agg="all")
    assert out.shape == (2, 15, L, D)
    # Zero head at init: every draw is the coarse prediction itself.
    assert torch.equal(out, y_init.repeat_interleave(3, dim=1))
    with pytest.raises(ValueError, match="n_draws"):
        EnergyRefiner(L, D, None, n_draws=1, **NET)


# slow: trains for hundreds of steps (make test-all); the fast suite keeps the short checks.
@pytest.mark.slow
def test_one_step_energy_refiner_keeps_the_spread_the_flow_step_loses() -> None:
    # Scaled target: +-2 on the active coordinates (std 2), 0 elsewhere.
    torch.manual_seed(0)
    res, active = train_on_two_point_residuals(EnergyRefiner(L, D, None, **NET), 300, L, D)
    sd = res.std(dim=1)  # (64, L, D) spread over the M residuals
    assert 1.5 < sd[:, active].mean() < 2.5
    assert sd[:, ~active].mean() < 0.5  # the inactive coordinates carry no spread
    assert res[..., active].mean().abs() < 0.5  # centred on the residual mean, 0
    torch.manual_seed(0)
    res_flow, _ = train_on_two_point_residuals(
        FlowRefiner(L, D, None, **NET, n_steps=1), 600, L, D
    )
    assert res_flow.std(dim=1)[:, active].mean() < 1.0


def test_energy_builds_from_conf_trains_and_predicts(tmp_path, cache_dir) -> None:
    from hydra.utils import instantiate
    from torch.utils.data import DataLoader

    from prediflow.lit.refiner_module import RefinerModule
    from prediflow.models.build import build_predictor_net, build_refiner_net, dims_of
    from prediflow.models.predictors.base import FrozenPredictor
    from prediflow.pipeline import PrediFlow
    from prediflow.residuals import estimate_refiner_alpha
    from prediflow.tasks.common import setup_data

    cfg = compose_cfg("train", [*tiny_overrides(tmp_path, cache_dir), "refiner=energy"])
    dm = setup_data(cfg)
    dims = dims_of(dm)
    refiner = build_refiner_net(cfg.refiner, dims, robot_cond=True)  # through the registry
    assert isinstance(refiner, EnergyRefiner) and refiner.n_draws == cfg.refiner.net.n_draws
    predictor = FrozenPredictor(build_predictor_net(cfg.predictor, dims))
    model = PrediFlow(predictor, refiner, dims.t_obs, dims.t_pred, dims.n_dct, True)
    module = RefinerModule(model, lr=1e-3, val_n=2, val_m=2, fps=dm.fps)
    loader = DataLoader(dm.train_dataset(epoch=0), batch_size=dm.batch_size)
    module.set_alpha(estimate_refiner_alpha(model, loader, n_batches=1))
    trainer = instantiate(
        cfg.trainer, logger=False, max_steps=2, limit_val_batches=1, enable_checkpointing=False
    )
    before = {k: v.clone() for k, v in refiner.state_dict().items()}
    trainer.fit(module, datamodule=dm)
    assert trainer.global_step == 2 and torch.isfinite(refiner.alpha)
    assert any(not torch.equal(before[k], v) for k, v in refiner.state_dict().items())
    model.eval()
    item = dm.eval_dataset("test")[0]
    t_obs, J = dims.t_obs, dims.n_joints
    human, robot = item["human"][None, :t_obs], item["robot"][None, :t_obs]
    out = model.predict(human, robot, n=3, m=4, agg="all")
    assert out.shape == (1, 12, dims.t_pred, J, 3) and bool(torch.isfinite(out).all())
