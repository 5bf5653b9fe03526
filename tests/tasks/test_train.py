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


def test_init_refiner_warm_starts_meanflow_from_a_flow_model_file(tmp_path, cache_dir) -> None:
    """init_refiner: a flow run's refiner starts MeanFlow (the interval embedding keeps its
    init); a file of another refiner or of other data is refused, naming what is wrong."""
    from prediflow.modelfile import save_model_file
    from prediflow.models.build import build_refiner_net, dims_of
    from prediflow.tasks.common import setup_data
    from prediflow.tasks.train import init_refiner_from
    from tests.helpers import write_tiny_model

    flow_file = write_tiny_model(tmp_path / "flow.pt", tmp_path / "run", cache_dir)
    cfg = compose_cfg("train", [*tiny_overrides(tmp_path / "mf", cache_dir), "refiner=meanflow"])
    dm = setup_data(cfg)
    meanflow = build_refiner_net(cfg.refiner, dims_of(dm), True)
    missing = init_refiner_from(meanflow, flow_file, dm.signature())
    assert missing and all(k.startswith("net.time_embed.gap.") for k in missing)
    flow_state = load_model_file(flow_file)["refiner"]
    got = meanflow.state_dict()
    assert torch.equal(
        got["net.time_embed.time.mlp.0.weight"], flow_state["net.time_embed.mlp.0.weight"]
    )
    assert float(got["alpha"]) == 1.0  # alpha travels with the weights
    with pytest.raises(ValueError, match="signature"):
        init_refiner_from(meanflow, flow_file, "another-data")
    gcn_cfg = compose_cfg("train", [*tiny_overrides(tmp_path / "gcn", cache_dir), "refiner=gcn"])
    gcn = build_refiner_net(gcn_cfg.refiner, dims_of(dm), True)
    gcn_file = save_model_file(
        tmp_path / "gcn.pt", "pipeline", {}, dm.signature(), dims_of(dm), meanflow, gcn
    )
    with pytest.raises(ValueError, match="does not fit this refiner"):
        init_refiner_from(meanflow, gcn_file, dm.signature())


def test_new_keys_at_null_keep_the_fingerprints_of_older_runs() -> None:
    """predictor.seed and init_refiner at null: runs made before they existed still resume
    (or only re-evaluate) instead of retraining."""
    from prediflow.tasks.train import training_fingerprint

    old = {
        "seed": 0,
        "refiner": {"name": "flow"},
        "predictor": {"name": "swiftdiff", "teacher": {}},
    }
    new = {
        **old,
        "init_refiner": None,
        "predictor": {"name": "swiftdiff", "seed": None, "teacher": {"seed": None}},
    }
    assert training_fingerprint(new) == training_fingerprint(old)
    assert training_fingerprint({**new, "init_refiner": "flow.pt"}) != training_fingerprint(old)
    seeded = {**new, "predictor": {"name": "swiftdiff", "seed": 1, "teacher": {"seed": 1}}}
    assert training_fingerprint(seeded) != training_fingerprint(old)
