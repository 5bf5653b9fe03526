"""Energy-score refiner (issue #15): the score by hand, its propriety, a one-step spread."""

from __future__ import annotations

import pytest
import torch

from prediflow.models.refiners import EnergyRefiner, FlowRefiner
from prediflow.models.refiners.energy import fair_energy_score
from tests.helpers import fit_conf_refiner_two_steps, train_on_two_point_residuals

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
    run = fit_conf_refiner_two_steps(tmp_path, cache_dir, "energy")
    cfg, dims, refiner, model, trainer = (
        run[k] for k in ("cfg", "dims", "refiner", "model", "trainer")
    )
    assert isinstance(refiner, EnergyRefiner) and refiner.n_draws == cfg.refiner.net.n_draws
    assert trainer.global_step == 2 and torch.isfinite(refiner.alpha)
    before = run["before"]
    assert any(not torch.equal(before[k], v) for k, v in refiner.state_dict().items())
    out = model.predict(run["human"], run["robot"], n=3, m=4, agg="all")
    assert out.shape == (1, 12, dims.t_pred, dims.n_joints, 3) and bool(torch.isfinite(out).all())
