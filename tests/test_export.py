"""``torch.export`` of predictor + refiner sampling (issue #17, item 4; prediflow/export.py).

Tiny perturbed pipelines (T_o = 4, T_p = 6, J = 2, K = 2, L = 5). The exported program, saved
and loaded again, must match eager ``PrediFlow.predict`` with the same seed to <= 1e-4 relative
(max |difference| / max |output|), and it must load and run with only torch importable.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import torch

from prediflow.export import (
    FixedSampler,
    draw_noise,
    example_inputs,
    export_pipeline,
    load_exported,
)
from prediflow.models.predictors import SwiftDiff, TransFusion
from prediflow.models.predictors.base import FrozenPredictor
from prediflow.models.refiners import (
    DeterministicRefiner,
    EnergyRefiner,
    FlowRefiner,
    GCNRefiner,
)
from prediflow.models.refiners.meanflow import MeanFlowRefiner
from prediflow.pipeline import PrediFlow

T_O, T_P, J, K, L = 4, 6, 2, 2, 5
NET = dict(latent=16, depth=1, n_heads=2, ff_dim=16, dropout=0.0)


def _perturb(module: torch.nn.Module, scale: float, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g))


def build(kind: str = "flow", robot: bool = True) -> PrediFlow:
    """A tiny pipeline with the refiner ``kind`` (flow, meanflow, det, gcn or none)."""
    torch.manual_seed(0)
    pred = SwiftDiff(T_O, T_P, J, L, latent=16, depth=1, dropout=0.0, eps_skip=True)
    _perturb(pred, 0.05, 1)
    rd = 3 * K if robot else None
    refs = {
        "flow": lambda: FlowRefiner(L, 3 * J, rd, n_steps=2, solver="midpoint", **NET),
        "meanflow": lambda: MeanFlowRefiner(L, 3 * J, rd, n_steps=2, **NET),
        "energy": lambda: EnergyRefiner(L, 3 * J, rd, **NET),
        "det": lambda: DeterministicRefiner(L, 3 * J, rd, **NET),
        "gcn": lambda: GCNRefiner(L, 3 * J, rd, hidden=8, num_stage=1, dropout=0.0),
        "none": lambda: None,
    }
    ref = refs[kind]()
    if ref is not None:
        _perturb(ref, 0.1, 2)
        ref.set_alpha(3.0)
    return PrediFlow(FrozenPredictor(pred), ref, T_O, T_P, L, robot_cond=robot).eval()


def observation(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(1, T_O, J, 3, generator=g), torch.randn(1, T_O, K, 3, generator=g)


def eager(model: PrediFlow, n: int, m: int, agg: str, seed: int) -> torch.Tensor:
    human, robot = observation()
    gen = torch.Generator().manual_seed(seed)
    return model.predict(human, robot if model.needs_robot else None, n, m, agg, gen)


def rel_err(got: torch.Tensor, want: torch.Tensor) -> float:
    return float((got - want).abs().max() / want.abs().max())


def test_fixed_sampler_is_predict_with_the_noise_as_inputs() -> None:
    model = build("flow")
    sampler = FixedSampler(model, 3, 4, "all")
    human, robot = observation()
    noise = draw_noise(sampler, 1, torch.Generator().manual_seed(9))
    with torch.no_grad():
        got = sampler(human, robot, **noise)
    want = eager(model, 3, 4, "all", seed=9)
    assert got.shape == (1, 12, T_P, J, 3)
    assert got.shape == want.shape and rel_err(got, want) <= 1e-6


@pytest.mark.parametrize(
    "kind,robot,agg",
    [
        ("flow", True, "mean"),
        ("flow", False, "all"),
        ("meanflow", True, "all"),
        ("energy", True, "all"),
        ("det", True, "mean"),
        ("gcn", True, "all"),
        ("none", False, "mean"),
    ],
)
def test_exported_file_matches_eager_predict(kind, robot, agg, tmp_path) -> None:
    model = build(kind, robot)
    n, m = 3, 2
    path = export_pipeline(model, tmp_path / "sampler.pt2", n, m, agg)
    program = load_exported(path)
    human, robot_obs = observation()
    sampler = FixedSampler(model, n, m, agg)
    noise = draw_noise(sampler, 1, torch.Generator().manual_seed(4))
    got = program(human=human, robot=robot_obs if model.needs_robot else None, **noise)
    want = eager(model, n, m, agg, seed=4)
    assert got.shape == want.shape
    assert rel_err(got, want) <= 1e-4


def test_exported_file_loads_and_runs_with_only_torch(tmp_path) -> None:
    model = build("flow")
    path = export_pipeline(model, tmp_path / "sampler.pt2", 3, 2, "mean")
    inputs = example_inputs(FixedSampler(model, 3, 2, "mean"), seed=1)
    with torch.no_grad():
        want = FixedSampler(model, 3, 2, "mean")(**inputs)
    torch.save({"inputs": inputs, "want": want}, tmp_path / "io.pt")
    script = textwrap.dedent(
        f"""
        import sys
        for name in ("prediflow", "lightning", "hydra", "omegaconf"):
            sys.modules[name] = None  # any import of these now fails
        import torch
        program = torch.export.load({str(path)!r}).module()
        io = torch.load({str(tmp_path / "io.pt")!r})
        got = program(**io["inputs"])
        err = float((got - io["want"]).abs().max() / io["want"].abs().max())
        assert err <= 1e-4, err
        print("ok", err)
        """
    )
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.startswith("ok")


def test_dynamic_batch_export_runs_any_batch(tmp_path) -> None:
    model = build("flow")
    path = export_pipeline(model, tmp_path / "dyn.pt2", 3, 2, "all", dynamic_batch=True)
    program = load_exported(path)
    sampler = FixedSampler(model, 3, 2, "all")
    for batch in (1, 3):
        inputs = example_inputs(sampler, batch, seed=batch)
        with torch.no_grad():
            want = sampler(**inputs)
        got = program(**inputs)
        assert got.shape == (batch, 6, T_P, J, 3) and rel_err(got, want) <= 1e-4


def test_export_refuses_a_ddim_predictor() -> None:
    pred = TransFusion(T_O, T_P, J, L, latent=16, depth=1, ff_dim=16, ddim_steps=2)
    model = PrediFlow(FrozenPredictor(pred), None, T_O, T_P, L, robot_cond=False)
    with pytest.raises(ValueError, match="SwiftDiff"):
        FixedSampler(model, 2, 1)


def test_bad_settings_are_refused() -> None:
    model = build("flow")
    with pytest.raises(ValueError, match="n and m"):
        FixedSampler(model, 0, 1)
    with pytest.raises(ValueError, match="agg"):
        FixedSampler(model, 2, 1, "median")
    model.refiner.alpha.fill_(float("nan"))
    with pytest.raises(ValueError, match="alpha"):
        FixedSampler(model, 2, 1)
