"""In-process training on the tiny simulated study: every refiner, checkpoints, bad inputs."""

from __future__ import annotations

import pytest
import torch

from prediflow.modelfile import load_model_file
from prediflow.pipeline import PrediFlow, StreamingPredictor
from prediflow.report.schema import TOP_LEVEL_KEYS, read_metrics
from tests.conftest import compose_cfg, tiny_overrides


def run_train(tmp_path, cache_dir, *extra: str):
    from prediflow.tasks.train import run

    cfg = compose_cfg("train", [*tiny_overrides(tmp_path, cache_dir), *extra])
    return run(cfg)


@pytest.mark.parametrize("refiner", ["flow", "det", "gcn"])
def test_fast_dev_run_each_refiner(refiner: str, tmp_path, cache_dir) -> None:
    metrics, objects = run_train(
        tmp_path, cache_dir, f"refiner={refiner}", "+trainer.fast_dev_run=true"
    )
    assert metrics["fast_dev_run"] and metrics["config"]["refiner"] == refiner
    loss = objects["trainer"].callback_metrics["train/loss_step"]
    assert torch.isfinite(loss)
    blob = load_model_file(tmp_path / "checkpoints" / "prediflow.pt")
    assert blob["config"]["refiner"]["name"] == refiner  # the resolved config travels along
    assert blob["config"]["data"]["name"] == "hrc_sim_tiny"


def test_train_evaluate_and_reload(tmp_path, cache_dir) -> None:
    metrics, objects = run_train(tmp_path, cache_dir, "refiner=flow")
    on_disk = read_metrics(tmp_path / "metrics.json")
    assert set(on_disk) <= set(TOP_LEVEL_KEYS)  # every key the writer writes is documented
    for split in ("val", "test"):
        for key in (
            "ade_best",
            "ade_median",
            "ade_worst",
            "fde_best",
            "mmade_median",
            "mmfde_worst",
            "apd",
            "fde_1s_median",
        ):
            assert key in on_disk[split], (split, key)
            assert on_disk[split][key] >= 0
    assert set(on_disk["timing"]) >= {"predictor_s", "refiner_s", "total_s", "device"}
    assert on_disk["config"] == {**on_disk["config"], "refiner": "flow", "robot_cond": True}
    assert on_disk["alpha"] > 0
    assert set(on_disk["baselines"]) == {
        "predictor",
        "sample_mean",
        "last_frame",
        "shrink",
        "knn",
        "knn_mean",
    }
    held = on_disk["baselines"]["last_frame"]
    assert held["ade_best"] == pytest.approx(held["ade_worst"])  # one deterministic sample
    # group (event type) metrics exist for the simulator's labels
    assert any(k.startswith("group/") for k in on_disk["test"])
    # The exported model rebuilds without Lightning and predicts (S, T_p, J, 3).
    model = PrediFlow.from_checkpoint(tmp_path / "checkpoints" / "prediflow.pt")
    dm = objects["datamodule"]
    item = dm.eval_dataset("test")[0]
    human, robot = item["human"][:30], item["robot"][:30]
    out = model.predict(human, robot, n=5, m=3, agg="all")
    assert out.shape == (15, 120, dm.n_joints, 3)
    assert torch.isfinite(out).all()
    # The same weights, reloaded, give the same samples for the same seed.
    gen = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    a = model.predict(human, robot, n=4, m=2, generator=gen())
    b = PrediFlow.from_checkpoint(tmp_path / "checkpoints" / "prediflow.pt").predict(
        human, robot, n=4, m=2, generator=gen()
    )
    assert torch.equal(a, b)
    # Streaming: nothing until T_o frames arrived, then predictions.
    stream = StreamingPredictor(model, n=3, m=2)
    outs = [stream.push(human[t], robot[t]) for t in range(30)]
    assert all(o is None for o in outs[:-1]) and outs[-1].shape == (3, 120, dm.n_joints, 3)


def test_predictor_only_run(tmp_path, cache_dir) -> None:
    metrics, _ = run_train(tmp_path, cache_dir, "refiner=none")
    assert metrics["config"]["refiner"] == "none"
    assert "refiner_s" not in metrics["timing"]
    # refiner=none reports the predictor itself as the main result
    assert metrics["test"]["ade_median"] == metrics["baselines"]["predictor"]["ade_median"]


def test_corrupt_checkpoint_is_a_clear_error(tmp_path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"definitely not a checkpoint")
    with pytest.raises(ValueError, match="corrupt or not a prediflow model file"):
        load_model_file(bad)
    with pytest.raises(FileNotFoundError):
        load_model_file(tmp_path / "missing.pt")


def test_predictor_from_other_data_is_refused(tmp_path, cache_dir) -> None:
    run_train(tmp_path / "a", cache_dir, "refiner=none")
    # The tiny study with another simulator seed has another data signature.
    ckpt = next((cache_dir / "predictors").glob("swiftdiff-*.pt"))
    with pytest.raises(ValueError, match="trained on data with signature"):
        run_train(
            tmp_path / "b",
            cache_dir,
            "refiner=none",
            "data.source.seed=1",
            f"predictor.ckpt={ckpt}",
        )


def test_robot_cond_needs_a_robot_stream(tmp_path, cache_dir) -> None:
    with pytest.raises(ValueError, match="no robot/partner stream"):
        run_train(tmp_path, cache_dir, "refiner=flow", "data.n_keypoints=null")


def test_train_then_evaluate_round_trip(tmp_path, cache_dir) -> None:
    from prediflow.tasks.evaluate import run as evaluate

    trained, _ = run_train(tmp_path / "train", cache_dir, "refiner=flow")
    ckpt = tmp_path / "train" / "checkpoints" / "prediflow.pt"
    cfg = compose_cfg(
        "evaluate",
        [f"ckpt={ckpt}", f"paths.output_dir={tmp_path / 'eval'}", f"paths.cache_dir={cache_dir}"],
    )
    again, _ = evaluate(cfg)
    # Same weights, same protocol, same seed: the same numbers.
    assert again["test"]["ade_median"] == pytest.approx(trained["test"]["ade_median"], rel=1e-6)
    cfg = compose_cfg(
        "evaluate",
        [
            f"ckpt={ckpt}",
            f"paths.output_dir={tmp_path / 'eval2'}",
            "n_steps=4",
            "agg=all",
            "splits=[test]",
        ],
    )
    multi, _ = evaluate(cfg)
    assert multi["config"]["n_steps"] == 4 and multi["config"]["agg"] == "all"
    assert (tmp_path / "eval2" / "metrics.json").is_file()
