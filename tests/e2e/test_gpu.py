"""GPU checks (``-m gpu``): one bf16 training step and the timing harness on CUDA."""

from __future__ import annotations

import pytest
import torch

from prediflow.flow.path import estimate_alpha
from prediflow.metrics.timing import time_inference
from prediflow.models.predictors import SwiftDiff
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.models.refiners import FlowRefiner
from prediflow.pipeline import PrediFlow

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device"),
]


def _pipeline(device: str) -> PrediFlow:
    predictor = SwiftDiff(30, 120, 24, 20, latent=128, depth=3, data_scale=0.1)
    refiner = FlowRefiner(20, 72, 24, latent=128, depth=3, n_heads=4, ff_dim=256)
    refiner.set_alpha(10.0)
    return PrediFlow(FrozenPredictor(predictor), refiner, 30, 120, 20, robot_cond=True).to(device)


def test_bf16_training_step_on_cuda() -> None:
    model = _pipeline("cuda")
    human = torch.randn(16, 150, 24, 3, device="cuda")
    robot = torch.randn(16, 150, 8, 3, device="cuda")
    y = model.encode(human.flatten(2))
    cond_h, cond_r = model.conditions(human[:, :30], robot[:, :30])
    y_init = model.predictor.sample(cond_h, 1)[:, 0]
    assert estimate_alpha(y - y_init) > 0
    opt = torch.optim.AdamW(model.refiner.parameters(), lr=1e-3)
    with torch.autocast("cuda", dtype=torch.bfloat16):
        loss = model.refiner.loss(y, y_init, cond_h, cond_r)
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)


def test_timing_harness_on_cuda() -> None:
    model = _pipeline("cuda").eval()
    human = torch.randn(1, 30, 24, 3, device="cuda")
    robot = torch.randn(1, 30, 8, 3, device="cuda")
    out = time_inference(lambda: model.predict(human, robot, n=50, m=10), torch.device("cuda"))
    assert out["mean_s"] > 0 and "cuda" in out["device"]
