"""A model's deployment defaults (N, M, agg) travel in its model file (issue #17, item 3)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from prediflow.modelfile import load_model_file
from prediflow.pipeline import Deployment, StreamingPredictor, load_pipeline
from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import write_tiny_model


def test_deployment_validates_and_resolves() -> None:
    d = Deployment.from_config({"n": 3, "m": 2, "agg": "all"})
    assert d == Deployment(3, 2, "all")
    assert d.resolve(None, None, None) == (3, 2, "all")
    assert d.resolve(7, None, "mean") == (7, 2, "mean")
    assert Deployment.from_config(None) == Deployment(50, 10, "mean")  # older model files
    assert Deployment.from_config({"m": 1}) == Deployment(50, 1, "mean")
    with pytest.raises(ValueError, match="deploy.n"):
        Deployment(0, 1)
    with pytest.raises(ValueError, match="deploy.m"):
        Deployment(2, True)
    with pytest.raises(ValueError, match="agg"):
        Deployment(2, 1, "median")
    with pytest.raises(ValueError, match="unknown keys"):
        Deployment.from_config({"n": 2, "dtype": "bfloat16"})
    with pytest.raises(ValueError, match="mapping"):
        Deployment.from_config([2, 1])


def test_realtime_preset_records_its_n_and_m() -> None:
    cfg = compose_cfg("train", ["experiment=realtime_cpu"])
    cpu = compose_cfg("train", ["experiment=cpu"])
    assert (cfg.deploy.n, cfg.deploy.m) == (cfg.eval.n, cfg.eval.m)
    assert cfg.deploy.n * cfg.deploy.m < cpu.deploy.n * cpu.deploy.m
    # The same training recipe as experiment=cpu: only what is sampled differs.
    for key in ("size", "recipe", "optim", "trainer", "data", "plateau_stop", "predictor"):
        assert cfg[key] == cpu[key], key


def _tiny_model_file(tmp: Path, cache: Path, deploy: list[str]) -> Path:
    cfg = compose_cfg("train", [*tiny_overrides(tmp, cache), *deploy])
    return write_tiny_model(tmp / "prediflow.pt", tmp, cache, cfg=cfg)


def test_model_file_defaults_drive_predict_and_stream(tmp_path: Path, cache_dir: Path) -> None:
    path = _tiny_model_file(tmp_path, cache_dir, ["deploy.n=3", "deploy.m=2", "deploy.agg=all"])
    assert load_model_file(path)["config"]["deploy"] == {"n": 3, "m": 2, "agg": "all"}
    model = load_pipeline(path)
    assert model.deploy == Deployment(3, 2, "all")
    human = torch.randn(model.t_obs, model.n_joints, 3) * 0.1
    robot = torch.randn(model.t_obs, model.n_keypoints, 3) * 0.1
    assert model.predict(human, robot).shape[0] == 6  # agg=all: S = N * M
    assert model.predict(human, robot, n=4, agg="mean").shape[0] == 4  # explicit wins
    stream = StreamingPredictor(model)
    assert (stream.n, stream.m, stream.agg) == (3, 2, "all")
    out = None
    for h, r in zip(human, robot, strict=True):
        out = stream.push(h, r)
    assert out is not None and out.shape[0] == 6


def test_a_crafted_deploy_entry_is_refused(tmp_path: Path, cache_dir: Path) -> None:
    path = _tiny_model_file(tmp_path, cache_dir, [])
    blob = load_model_file(path)
    blob["config"]["deploy"] = {"n": -1, "m": 1, "agg": "mean"}
    bad = tmp_path / "bad.pt"
    torch.save(blob, bad)
    with pytest.raises(ValueError, match=r"bad\.pt.*deploy\.n"):
        load_pipeline(bad)


def test_default_model_file_keeps_fifty_by_ten(tmp_path: Path, cache_dir: Path) -> None:
    model = load_pipeline(_tiny_model_file(tmp_path, cache_dir, []))
    cfg = compose_cfg("train", tiny_overrides(tmp_path, cache_dir))
    assert model.deploy == Deployment(cfg.eval.n, cfg.eval.m, cfg.agg)
