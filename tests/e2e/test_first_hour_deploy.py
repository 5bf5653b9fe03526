"""The deployment example runs as written, and the model states its input contract (issue #20)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import torch

import prediflow.pipeline as pipeline_module
from prediflow.pipeline import PrediFlow, StreamingPredictor, load_pipeline
from tests.helpers import write_tiny_model

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Path:
    tmp = tmp_path_factory.mktemp("deploy")
    return write_tiny_model(tmp / "prediflow.pt", tmp, cache_dir)


def load_example() -> ModuleType:
    """``examples/deploy.py`` as a module (examples/ is not a package)."""
    spec = importlib.util.spec_from_file_location(
        "deploy_example", REPO / "examples" / "deploy.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_predicts_a_test_window_and_streams(model_file, cache_dir) -> None:
    deploy = load_example()
    args = [str(model_file), "--cache-dir", str(cache_dir), "--n", "3", "--m", "2"]
    out = deploy.main([*args, "--frames", "40", "--no-pace", "--every", "2"])
    assert out["samples"].shape == (3, 120, 24, 3)
    assert 0 < out["ade_best"] <= out["ade_median"]
    assert len(out["latencies"]) == 5  # frames 29..39 are ready; the even ones predict
    assert 0 < out["p50_s"] <= out["p90_s"] and out["budget_s"] == pytest.approx(2 / 60)


def test_model_exposes_its_input_contract(model_file) -> None:
    model = load_pipeline(model_file)
    assert isinstance(model, PrediFlow) and not model.training
    assert (model.t_obs, model.n_joints, model.n_keypoints, model.needs_robot) == (30, 24, 8, True)
    doc = pipeline_module.__doc__
    for word in ("metres", "robot-base frame", "fps", "n_joints", "n_keypoints"):
        assert word in doc


def test_wrong_joint_count_is_named_in_joints(model_file) -> None:
    model = load_pipeline(model_file)
    human, robot = torch.zeros(30, 20, 3), torch.zeros(30, 8, 3)
    with pytest.raises(ValueError, match=r"human has 20 joints, the model expects 24 \(human: "):
        model.predict(human, robot, n=2, m=2)
    with pytest.raises(ValueError, match="robot has 5 keypoints, the model expects 8"):
        model.predict(torch.zeros(30, 24, 3), torch.zeros(30, 5, 3), n=2, m=2)
    stream = StreamingPredictor(model, n=2, m=2)
    with pytest.raises(ValueError, match="a human frame has 20 joints, the model expects 24"):
        stream.push(np.zeros((20, 3)), np.zeros((8, 3)))
    with pytest.raises(ValueError, match="a robot frame has 7 keypoints, the model expects 8"):
        stream.push(np.zeros((24, 3)), np.zeros((7, 3)))
    assert not stream.ready


def test_push_without_predicting_only_buffers(model_file) -> None:
    model = load_pipeline(model_file)
    stream = StreamingPredictor(model, n=2, m=2)
    for _ in range(model.t_obs):
        assert stream.push(np.zeros((24, 3)), np.zeros((8, 3)), predict=False) is None
    assert stream.ready
    assert stream.push(np.zeros((24, 3)), np.zeros((8, 3))).shape == (2, 120, 24, 3)


def readme_deploy_snippet() -> list[str]:
    """The code lines of the README's deployment snippet."""
    text = (REPO / "README.md").read_text()
    match = re.search(r"Deployment.*?```python\n(.*?)```", text, flags=re.S)
    assert match, "README has no deployment snippet"
    return [line.strip() for line in match.group(1).splitlines() if line.strip()]


def code(line: str) -> str:
    """A line without its comment and surrounding blanks ("" for a comment-only line)."""
    return re.sub(r"(^|\s+)#.*$", "", line.strip())


def test_readme_snippet_is_taken_from_the_example() -> None:
    example = {code(line) for line in (REPO / "examples" / "deploy.py").read_text().splitlines()}
    snippet = [code(line) for line in readme_deploy_snippet() if code(line)]
    assert len(snippet) == 5
    missing = [line for line in snippet if line not in example]
    assert not missing, f"README deployment lines not in examples/deploy.py: {missing}"
