"""Cosine schedule, DDIM timesteps, mask completion and the DDIM/one-step formulas."""

from __future__ import annotations

import pytest
import torch

from prediflow.models.predictors.diffusion import (
    GaussianDiffusion,
    complete_history,
    cosine_alpha_hat,
    ddim_timesteps,
    history_projector,
)
from prediflow.ops.dct import from_dct, to_dct
from prediflow.ops.padding import pad_last_frame

T_OBS, T_PRED, L, D = 10, 20, 8, 6
T = T_OBS + T_PRED


def _cond(B: int = 3, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(B, T_OBS, D, generator=g, dtype=torch.float64)
    return to_dct(pad_last_frame(obs, T), L)  # (B, L, D)


@pytest.mark.parametrize(
    ("t", "expected"),
    [(0, 0.999959), (951, 5.59e-3), (981, 7.87e-4), (991, 1.55e-4), (999, 2.43e-9)],
)
def test_cosine_alpha_hat_matches_anchor_values(t: int, expected: float) -> None:
    ah = cosine_alpha_hat(1000)
    assert ah.shape == (1000,)
    assert ah[t].item() == pytest.approx(expected, rel=0.02)


def test_cosine_alpha_hat_is_decreasing_and_float32_buffer() -> None:
    ah = cosine_alpha_hat(1000)
    assert torch.all(ah[1:] < ah[:-1])
    diff = GaussianDiffusion()
    assert diff.alpha_hat.dtype == torch.float32
    assert "alpha_hat" not in diff.state_dict()  # rebuilt from the constructor arguments


@pytest.mark.parametrize(("steps", "last"), [(100, 991), (50, 981), (20, 951)])
def test_ddim_timesteps(steps: int, last: int) -> None:
    seq, prev = ddim_timesteps(1000, steps)
    stride = 1000 // steps
    assert seq == list(range(1, 1000, stride))
    assert len(seq) == steps and seq[0] == 1 and seq[-1] == last
    assert prev == [0, *seq[:-1]]
    assert GaussianDiffusion(ddim_steps=steps).last_timestep() == last


def test_ddim_timesteps_rejects_bad_counts() -> None:
    for steps in (0, 30, 1000):  # 30 would give 31 steps, 1000 a timestep of 1000
        with pytest.raises(ValueError, match="ddim_steps must divide"):
            ddim_timesteps(1000, steps)


@pytest.mark.parametrize(
    ("steps", "tol_mean", "tol_std", "prediction"),
    [
        (100, 0.06, 0.13, "eps"),
        (500, 0.05, 0.05, "eps"),
        (100, 0.06, 0.13, "v"),
        (100, 0.06, 0.13, "x0"),
    ],
)
def test_ddim_with_the_exact_score_of_gaussian_data_recovers_it(
    steps: int, tol_mean: float, tol_std: float, prediction: str
) -> None:
    # For x0 ~ N(mu, sig^2) the optimal eps-model (and so the optimal v/x0-model) is analytic; DDIM
    # with it must reproduce the data's mean and std, closer with more steps (no history:
    # t_obs = 0, nothing completed).
    diff = GaussianDiffusion(ddim_steps=20, prediction=prediction).double()
    ah = diff.alpha_hat
    mu = torch.linspace(-2, 2, L * D, dtype=torch.float64).view(L, D)
    sig = torch.linspace(0.05, 3, L * D, dtype=torch.float64).view(L, D)

    def exact(x_t, t, cond, cond_mask):
        a = ah[t].view(-1, 1, 1)
        eps = (1 - a).sqrt() * (x_t - a.sqrt() * mu) / (a * sig**2 + 1 - a)
        if prediction == "eps":
            return eps
        x0 = (x_t - (1 - a).sqrt() * eps) / a.sqrt()
        if prediction == "x0":
            return x0
        return a.sqrt() * eps - (1 - a).sqrt() * x0  # v (Salimans & Ho 2022)

    g = torch.Generator().manual_seed(0)
    cond = torch.zeros(1, L, D, dtype=torch.float64)
    out = diff.ddim_sample(exact, cond, 4000, 0, T, steps=steps, generator=g)[0]  # (N, L, D)
    # Errors in units of the data's std (sampling error of the mean: 1 / sqrt(4000) = 0.016).
    assert ((out.mean(0) - mu) / sig).abs().max() < tol_mean
    assert ((out.std(0) / sig) - 1).abs().max() < tol_std


@pytest.mark.parametrize("prediction", ["eps", "v", "x0"])
def test_x0_eps_inverts_the_training_target(prediction: str) -> None:
    # A network that outputs its target exactly implies the true (x0, eps) at every t.
    diff = GaussianDiffusion(prediction=prediction).double()
    g = torch.Generator().manual_seed(3)
    x0, noise = _cond(), torch.randn(3, L, D, dtype=torch.float64, generator=g)
    t = torch.tensor([1, 500, 991])
    x_t = diff.q_sample(x0, t, noise)
    x0_hat, eps_hat = diff.x0_eps(diff.target(x0, t, noise), x_t, t)
    torch.testing.assert_close(x0_hat, x0)
    torch.testing.assert_close(eps_hat, noise)


@pytest.mark.parametrize("prediction", ["eps", "v", "x0"])
def test_x0_error_of_the_exact_model_is_the_posterior_variance(prediction: str) -> None:
    # For x0 ~ N(0, sig^2) the best estimate from x_t has error variance
    # sig^2 (1 - a) / (a sig^2 + 1 - a) (Gaussian posterior), whatever the parameterisation.
    diff = GaussianDiffusion(prediction=prediction).double()
    sig = 2.0

    def exact(x_t, t, cond, cond_mask):
        a = diff.alpha_hat[t].view(-1, 1, 1)
        x0 = a.sqrt() * sig**2 * x_t / (a * sig**2 + 1 - a)
        eps = (x_t - a.sqrt() * x0) / (1 - a).sqrt()
        if prediction == "x0":
            return x0
        return eps if prediction == "eps" else a.sqrt() * eps - (1 - a).sqrt() * x0

    g = torch.Generator().manual_seed(4)
    x0 = sig * torch.randn(4000, L, D, dtype=torch.float64, generator=g)
    for t in (100, 951):
        a = diff.alpha_hat[t].item()
        expected = sig**2 * (1 - a) / (a * sig**2 + 1 - a)
        assert diff.x0_error(exact, x0, None, t, g) == pytest.approx(expected, rel=0.02)


def test_v_and_x0_targets_and_unknown_predictions_are_rejected() -> None:
    diff = GaussianDiffusion(prediction="v").double()
    x0, noise = _cond(), torch.randn(3, L, D, dtype=torch.float64)
    a = diff.alpha_hat[500]
    torch.testing.assert_close(diff.target(x0, 500, noise), a.sqrt() * noise - (1 - a).sqrt() * x0)
    torch.testing.assert_close(GaussianDiffusion(prediction="x0").target(x0, 500, noise), x0)
    with pytest.raises(ValueError, match="prediction must be one of"):
        GaussianDiffusion(prediction="score")


def test_complete_history_of_the_observation_reproduces_its_lowpassed_history() -> None:
    cond = _cond()
    out = complete_history(cond, cond, T_OBS, T)
    torch.testing.assert_close(out, cond, rtol=0, atol=1e-12)
    hist = from_dct(out, T)[:, :T_OBS]
    torch.testing.assert_close(hist, from_dct(cond, T)[:, :T_OBS], rtol=0, atol=1e-12)


def test_complete_history_pulls_the_history_towards_the_observation() -> None:
    cond = _cond()
    sample = torch.randn(cond.shape, dtype=cond.dtype, generator=torch.Generator().manual_seed(1))
    out = complete_history(sample, cond, T_OBS, T)

    def hist_err(y: torch.Tensor) -> torch.Tensor:
        return (from_dct(y, T)[:, :T_OBS] - from_dct(cond, T)[:, :T_OBS]).norm()

    assert hist_err(out) < 0.5 * hist_err(sample)


def test_complete_history_broadcasts_and_equals_the_projector_form() -> None:
    cond = _cond()  # (B, L, D)
    g = torch.Generator().manual_seed(2)
    sample = torch.randn(3, 4, L, D, dtype=cond.dtype, generator=g)  # (B, N, L, D)
    out = complete_history(sample, cond[:, None], T_OBS, T)
    proj = history_projector(L, T_OBS, T, dtype=cond.dtype)
    assert out.shape == sample.shape
    torch.testing.assert_close(out, sample + proj @ (cond[:, None] - sample))


def test_q_sample_and_one_step_x0_are_inverse() -> None:
    diff = GaussianDiffusion().double()
    x0, noise = _cond(), torch.randn(3, L, D, dtype=torch.float64)
    t = torch.tensor([1, 500, 981])
    x_t = diff.q_sample(x0, t, noise)
    torch.testing.assert_close(diff.one_step_x0(noise, x_t, t), x0)
    torch.testing.assert_close(diff.one_step_x0(noise[2:], x_t[2:], 981), x0[2:])


def test_denoising_loss_drops_the_condition_per_sample() -> None:
    diff = GaussianDiffusion()
    seen: list[torch.Tensor] = []

    def model(x_t, t, cond, cond_mask):
        assert t.min() >= 1 and t.max() <= 999
        seen.append(cond_mask)
        return torch.zeros_like(x_t)

    x0 = torch.randn(512, L, D)
    g = torch.Generator().manual_seed(0)
    loss = diff.denoising_loss(model, x0, x0, p_uncond=0.2, generator=g)
    assert loss.item() == pytest.approx(1.0, abs=0.05)  # E[eps^2] with a zero model
    keep = seen[0].float().mean().item()
    assert 0.7 < keep < 0.9  # about 80 % of the rows keep their condition
    diff.denoising_loss(model, x0, x0, p_uncond=0.0, generator=g)
    assert seen[-1].all()


def test_ddim_with_an_oracle_recovers_consistent_data() -> None:
    # x0 equals the known signal, and the model returns the exact noise of x_t w.r.t. x0: DDIM
    # (eta = 0) must end at x0 up to the t = 0 noise level (std 6.4e-3) of the completion.
    diff = GaussianDiffusion(ddim_steps=20)
    x0 = _cond().float()  # (B, L, D)
    ah = diff.alpha_hat

    def oracle(x_t, t, cond, cond_mask):
        a = ah[t][:, None, None]
        return (x_t - a.sqrt() * cond) / (1 - a).sqrt()

    g = torch.Generator().manual_seed(0)
    out = diff.ddim_sample(oracle, x0, n=2, t_obs=T_OBS, n_frames=T, generator=g)
    assert out.shape == (3, 2, L, D)
    torch.testing.assert_close(out, x0[:, None].expand_as(out), rtol=0, atol=0.05)


def test_samplers_are_reproducible_with_a_generator_and_accept_start_noise() -> None:
    diff = GaussianDiffusion(ddim_steps=5)
    cond = _cond().float()

    def model(x_t, t, cond, cond_mask):
        return 0.5 * x_t

    def run(fn, seed):
        return fn(model, cond, 4, T_OBS, T, generator=torch.Generator().manual_seed(seed))

    assert torch.equal(run(diff.ddim_sample, 0), run(diff.ddim_sample, 0))
    assert not torch.equal(run(diff.ddim_sample, 0), run(diff.ddim_sample, 1))
    x_T = torch.randn(3, 4, L, D)
    one = diff.one_step_sample(model, cond, 4, T_OBS, T, 981, x_T=x_T, complete=False)
    torch.testing.assert_close(one, diff.one_step_x0(0.5 * x_T, x_T, 981))


def test_grid_frac_trains_on_the_samplers_timesteps() -> None:
    """grid_frac = 1: only DDIM timesteps; 0: the anchors' uniform draw, unchanged; 0.5: half."""
    from prediflow.models.predictors.diffusion import GaussianDiffusion

    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    grid = set(GaussianDiffusion(1000, 20).timesteps()[0])
    on = GaussianDiffusion(1000, 20, "x0", grid_frac=1.0).sample_timesteps(4000, "cpu", gen())
    assert set(on.tolist()) <= grid | {1} and len(set(on.tolist())) == 20
    off = GaussianDiffusion(1000, 20, "x0", grid_frac=0.0).sample_timesteps(4000, "cpu", gen())
    assert torch.equal(off, torch.randint(1, 1000, (4000,), generator=gen()))
    half = GaussianDiffusion(1000, 20, "x0", grid_frac=0.5).sample_timesteps(4000, "cpu", gen())
    on_grid = torch.isin(half, torch.tensor(sorted(grid))).float().mean().item()
    assert 0.47 < on_grid < 0.55  # 0.5 + 0.5 * 20 / 999 expected
    assert half.min() >= 1 and half.max() <= 999
    with pytest.raises(ValueError, match="grid_frac"):
        GaussianDiffusion(1000, 20, grid_frac=1.5)
