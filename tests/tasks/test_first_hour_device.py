"""The evaluation runs on the configured device and metrics.json says which (issue #20)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from prediflow.tasks.common import eval_device, resolve_device
from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import write_tiny_model

NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the CPU-only refusal")


def test_auto_follows_the_trainer_accelerator() -> None:
    assert resolve_device("auto", "cpu") == torch.device("cpu")
    assert resolve_device(None, "cpu") == torch.device("cpu")
    assert resolve_device("cpu", "gpu") == torch.device("cpu")  # explicit beats the trainer
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto", "auto").type == expected


@pytest.mark.parametrize("name", ["meta", "bogus", "cuda:x"])
def test_devices_that_cannot_evaluate_are_refused(name: str) -> None:
    with pytest.raises(ValueError, match=f"eval.device={name}: "):
        resolve_device(name)


@NO_CUDA
@pytest.mark.parametrize(("requested", "accelerator"), [("cuda", "cpu"), ("auto", "gpu")])
def test_cuda_without_a_gpu_is_a_clear_error(requested: str, accelerator: str) -> None:
    with pytest.raises(ValueError, match="CUDA is not available here"):
        resolve_device(requested, accelerator)


def test_train_config_default_is_the_trainers_device(tmp_path) -> None:
    cfg = compose_cfg("train", tiny_overrides(tmp_path, tmp_path / "cache"))
    assert cfg.eval.device == "auto" and cfg.trainer.accelerator == "cpu"
    assert eval_device(cfg) == torch.device("cpu")


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Path:
    tmp = tmp_path_factory.mktemp("device")
    return write_tiny_model(tmp / "prediflow.pt", tmp, cache_dir)


def run_evaluate(model_file: Path, tmp: Path, cache_dir: Path, device: str):  # noqa: ANN201
    from prediflow.tasks.evaluate import run

    cfg = compose_cfg(
        "evaluate",
        [
            f"ckpt={model_file}",
            f"device={device}",
            "splits=[val,test]",
            f"paths.cache_dir={cache_dir}",
            f"paths.output_dir={tmp}",
        ],
    )
    return run(cfg)


def test_evaluate_runs_and_records_the_configured_device(model_file, tmp_path, cache_dir) -> None:
    metrics, objects = run_evaluate(model_file, tmp_path, cache_dir, "cpu")
    assert metrics["config"]["device"] == "cpu"
    assert "(cpu" in metrics["timing"]["device"]
    assert {p.device.type for p in objects["model"].parameters()} == {"cpu"}


@pytest.mark.parametrize("device", ["meta", "cuda"])
def test_evaluate_refuses_a_bad_device_before_loading(model_file, tmp_path, device) -> None:
    if device == "cuda" and torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    with pytest.raises(ValueError, match=f"^device={device}: "):
        run_evaluate(model_file, tmp_path, tmp_path / "unused-cache", device)
    assert not (tmp_path / "unused-cache").exists()  # failed before building any data


def test_evaluate_refuses_a_predictor_file_by_name(model_file, tmp_path) -> None:
    """A predictor.pt (pretrain.py's) given to evaluate.py: a clear error, not a missing key."""
    from prediflow.modelfile import load_model_file

    blob = load_model_file(model_file)
    predictor_file = tmp_path / "predictor.pt"
    torch.save({**blob, "kind": "predictor", "refiner": None}, predictor_file)
    assert load_model_file(predictor_file)["kind"] == "predictor"
    with pytest.raises(ValueError, match="is a predictor model file.*pretrain.py mode=eval"):
        run_evaluate(predictor_file, tmp_path, tmp_path / "unused-cache", "cpu")
    assert not (tmp_path / "unused-cache").exists()
