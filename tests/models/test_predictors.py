"""Coarse predictors: shapes, frozen wrapper, checkpoints, distillation and toy training."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from torch import nn

from prediflow.models.predictors import (
    Distiller,
    DLow,
    FrozenPredictor,
    HumanMAC,
    Predictor,
    SwiftDiff,
    TransFusion,
    n_params,
    one_step_teacher_loss,
    student_loss,
)
from prediflow.ops.dct import from_dct, to_dct
from prediflow.ops.padding import pad_last_frame

T_OBS, T_PRED, J, L = 10, 20, 2, 8
T, D = T_OBS + T_PRED, 3 * J
KW = {"t_obs": T_OBS, "t_pred": T_PRED, "n_joints": J, "n_dct": L}
TINY_TF = {"latent": 32, "depth": 1, "n_heads": 4, "ff_dim": 64, "ddim_steps": 5}
TINY_DLOW = {"nk": 4, "nz": 8, "rnn_dim": 16, "enc_hidden": [32], "dec_hidden": [32]}

FACTORIES: dict[str, Callable[..., Predictor]] = {
    "transfusion": lambda **o: TransFusion(**KW, **TINY_TF, **o),
    "transfusion_one_step": lambda **o: TransFusion(**KW, **TINY_TF, one_step=True, **o),
    "humanmac": lambda **o: HumanMAC(**KW, **{**TINY_TF, "depth": 2}, **o),
    "swiftdiff": lambda **o: SwiftDiff(**KW, latent=32, depth=2, **o),
    "swiftdiff_eps": lambda **o: SwiftDiff(**KW, latent=32, depth=2, loss_mode="eps", **o),
    "dlow_vae": lambda **o: DLow(**KW, **TINY_DLOW, map_hidden=[32], **o),
    "dlow": lambda **o: DLow(**KW, **TINY_DLOW, map_hidden=[32], stage="dlow", **o),
}


def toy_windows(B: int, g: torch.Generator) -> torch.Tensor:
    """(B, T, D) sinusoids with a random phase per window (a smooth, learnable toy signal)."""
    t = torch.arange(T, dtype=torch.float32)[None, :, None]
    phase = torch.rand(B, 1, 1, generator=g) * 2 * math.pi
    freq = torch.linspace(0.1, 0.3, D)[None, None, :]
    return 0.5 * torch.sin(freq * t + phase)


def perturb(model: nn.Module, seed: int = 0) -> nn.Module:
    """Make the zero-initialised heads non-zero so that outputs depend on every weight."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))
    return model


@pytest.mark.parametrize("name", list(FACTORIES))
def test_shapes_of_sample_predict_and_loss(name: str) -> None:
    model = FACTORIES[name]()
    g = torch.Generator().manual_seed(0)
    x = toy_windows(3, g)  # (B, T, D)
    obs = x[:, :T_OBS].unflatten(-1, (J, 3))  # (B, T_o, J, 3)
    cond = model.condition(obs)
    torch.testing.assert_close(cond, to_dct(pad_last_frame(x[:, :T_OBS], T), L))
    assert model.sample(cond, 5, g).shape == (3, 5, L, D)
    assert model.predict(obs, 5, g).shape == (3, 5, T_PRED, J, 3)
    loss = model.loss(x, g)
    assert loss.dim() == 0 and torch.isfinite(loss)
    loss.backward()
    assert "dct" not in model.state_dict()
    if name.startswith("dlow"):  # one of the two stages is frozen
        assert n_params(model) > n_params(model, trainable_only=True)


def test_predict_returns_the_future_of_the_sampled_window() -> None:
    model = perturb(FACTORIES["swiftdiff"]()).eval()
    x = toy_windows(2, torch.Generator().manual_seed(0))
    obs = x[:, :T_OBS].unflatten(-1, (J, 3))
    y = model.sample(model.condition(obs), 3, torch.Generator().manual_seed(1))
    pred = model.predict(obs, 3, torch.Generator().manual_seed(1))
    torch.testing.assert_close(pred, from_dct(y, T)[:, :, T_OBS:].unflatten(-1, (J, 3)))


def test_condition_rejects_wrong_shapes() -> None:
    with pytest.raises(ValueError, match="expected"):
        FACTORIES["swiftdiff"]().condition(torch.zeros(2, T_OBS + 1, J, 3))


def test_dlow_draws_extra_rounds_when_more_samples_than_heads() -> None:
    model = perturb(FACTORIES["dlow"]()).eval()
    cond = model.condition(toy_windows(2, torch.Generator().manual_seed(0))[:, :T_OBS])
    out = model.sample(cond, 9, torch.Generator().manual_seed(0))  # nk = 4 -> 3 rounds
    assert out.shape == (2, 9, L, D)
    assert model.codes(model.history(cond), 9).shape == (2, 9, TINY_DLOW["nz"])
    assert all(not p.requires_grad for p in model.vae.parameters())


def test_frozen_predictor_stays_in_eval_without_grads() -> None:
    outer = nn.Module()
    outer.frozen = FrozenPredictor(perturb(FACTORIES["swiftdiff"](dropout=0.5)))
    outer.head = nn.Linear(2, 2)
    outer.train()
    assert outer.training and outer.head.training and outer.frozen.training
    assert all(not m.training for m in outer.frozen.predictor.modules())
    assert all(not p.requires_grad for p in outer.frozen.parameters())
    cond = torch.randn(2, L, D)
    a = outer.frozen.sample(cond, 4, torch.Generator().manual_seed(0))
    b = outer.frozen.sample(cond, 4, torch.Generator().manual_seed(0))
    assert torch.equal(a, b)  # dropout is off
    assert not a.requires_grad
    assert (outer.frozen.t_obs, outer.frozen.n_dct, outer.frozen.dim) == (T_OBS, L, D)


@pytest.mark.parametrize("name", ["transfusion", "humanmac", "swiftdiff", "dlow"])
def test_state_dict_round_trip_gives_identical_samples(name: str, tmp_path: Path) -> None:
    torch.manual_seed(0)
    src = perturb(FACTORIES[name]()).eval()
    torch.save(src.state_dict(), tmp_path / "model.pt")
    torch.manual_seed(1)
    dst = FACTORIES[name]()
    dst.load_state_dict(torch.load(tmp_path / "model.pt", weights_only=True))
    dst.eval()
    cond = torch.randn(2, L, D)
    a = src.sample(cond, 3, torch.Generator().manual_seed(7))
    b = dst.sample(cond, 3, torch.Generator().manual_seed(7))
    assert torch.equal(a, b)


def _fit(model: Predictor, steps: int, lr: float = 3e-3) -> tuple[float, float]:
    """Train on toy windows; return the loss on a fixed batch (fixed noise) before and after."""
    x_eval = toy_windows(64, torch.Generator().manual_seed(123))

    def evaluate() -> float:
        model.eval()
        with torch.no_grad():
            value = model.loss(x_eval, torch.Generator().manual_seed(0)).item()
        model.train()
        return value

    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    before, g = evaluate(), torch.Generator().manual_seed(1)
    for _ in range(steps):
        loss = model.loss(toy_windows(16, g), g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return before, evaluate()


@pytest.mark.parametrize("name", ["transfusion", "humanmac", "swiftdiff", "swiftdiff_eps"])
def test_training_on_a_toy_signal_lowers_the_loss(name: str) -> None:
    torch.manual_seed(0)
    before, after = _fit(FACTORIES[name](dropout=0.0), 100)
    assert after < 0.5 * before


def test_dlow_two_stage_training_lowers_both_losses() -> None:
    torch.manual_seed(0)
    model = FACTORIES["dlow_vae"]()
    before, after = _fit(model, 100)
    assert after < 0.5 * before
    model.set_stage("dlow")
    before, after = _fit(model, 60)
    assert after < before


def test_distillation_losses_fall() -> None:
    torch.manual_seed(0)
    teacher = FACTORIES["transfusion"](dropout=0.0)
    _fit(teacher, 60)  # a teacher with a non-trivial sampler
    teacher = FrozenPredictor(teacher)
    cond = teacher.condition(toy_windows(16, torch.Generator().manual_seed(5))[:, :T_OBS])

    def fall(student: nn.Module, loss_fn: Callable, teacher: nn.Module) -> tuple[float, float]:
        opt = torch.optim.Adam(student.parameters(), lr=3e-3)
        losses = []
        for step in range(50):
            loss = loss_fn(student, teacher, cond, torch.Generator().manual_seed(step % 4))
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        return sum(losses[:5]) / 5, sum(losses[-5:]) / 5

    one_step = FACTORIES["transfusion_one_step"](dropout=0.0)
    first, last = fall(one_step, one_step_teacher_loss, teacher)
    assert last < 0.5 * first
    student = FACTORIES["swiftdiff"](dropout=0.0)
    first, last = fall(student, student_loss, FrozenPredictor(one_step))
    assert last < 0.5 * first

    distiller = Distiller(student, one_step, stage="student")
    distiller.train()
    assert not distiller.teacher.predictor.training
    loss = distiller.loss(toy_windows(4, torch.Generator().manual_seed(0)))
    assert torch.isfinite(loss)
    assert distiller.sample(cond[:2], 3).shape == (2, 3, L, D)


def test_dlow_pairwise_distances_match_explicit_differences() -> None:
    from prediflow.models.predictors.dlow import pairwise_sq_dists

    g = torch.Generator().manual_seed(0)
    x = torch.randn(3, 5, 7, generator=g, dtype=torch.float64)
    explicit = (x[:, :, None] - x[:, None, :]).pow(2).sum(-1)  # (3, 5, 5)
    torch.testing.assert_close(pairwise_sq_dists(x), explicit)
    assert torch.diagonal(pairwise_sq_dists(x), dim1=1, dim2=2).abs().max() < 1e-12
