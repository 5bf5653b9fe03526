"""Predictors work relative to the last observed pose: translating the input translates samples."""

from __future__ import annotations

import pytest
import torch

from prediflow.models.predictors import DLow, HumanMAC, SwiftDiff, TransFusion

SMALL = {"t_obs": 6, "t_pred": 10, "n_joints": 2, "n_dct": 8}


def _perturb(model: torch.nn.Module) -> None:
    # Zero-initialised heads would make the check trivial; give every weight some value.
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=gen))


@pytest.mark.parametrize(
    "make",
    [
        lambda: TransFusion(**SMALL, latent=16, depth=1, n_heads=2, ff_dim=16, ddim_steps=4),
        lambda: HumanMAC(**SMALL, latent=16, depth=2, n_heads=2, ff_dim=16, ddim_steps=4),
        lambda: SwiftDiff(**SMALL, latent=16, depth=1),
        lambda: DLow(**SMALL, nk=3, nz=4, rnn_dim=8, stage="dlow"),
    ],
)
def test_samples_are_translation_equivariant(make) -> None:
    model = make().eval()
    _perturb(model)
    obs = torch.randn(3, SMALL["t_obs"], SMALL["n_joints"], 3)
    move = torch.tensor([0.7, -1.2, 0.4])  # metres, like walking around the robot base
    a = model.predict(obs, 3, generator=torch.Generator().manual_seed(1))
    b = model.predict(obs + move, 3, generator=torch.Generator().manual_seed(1))
    assert torch.allclose(b, a + move, atol=1e-4)
    # and the training targets are small: the window relative to the last observed pose
    x_full = torch.randn(2, 16, 6) * 0.01 + 5.0
    x0, cond = model.split_window(x_full)
    assert x0.abs().max() < 1.0 and cond.abs().max() < 1.0
