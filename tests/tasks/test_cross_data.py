"""Cross-data evaluation: a model trained on one folder, evaluated on another (issue #16 item 1).

Three synthetic npz folders written in the test: A (trained on), B (the same layout, other
motion) and C (another joint count or frame rate). A model file from A evaluates on every window
of every trial of B with a WARNING and ``data.same_as_training = false``; C is refused naming
what differs; a predictor trained on A is still refused for training on B.
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from prediflow.data.trial import save_trial_dir
from prediflow.report.schema import TOP_LEVEL_KEYS, read_metrics
from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import NPZ, n_windows, toy_trials


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A tiny model trained on folder A (``experiment=tiny data=npz``), and its cache dir."""
    from prediflow.tasks.train import run

    root = tmp_path_factory.mktemp("cross")
    save_trial_dir(toy_trials(seed=0), root / "A")
    cache, out = root / "cache", root / "train"
    cfg = compose_cfg(
        "train",
        [*tiny_overrides(out, cache), *NPZ, f"data.source.root={root / 'A'}"],
    )
    run(cfg)
    return {"root": root, "model": out / "checkpoints" / "prediflow.pt", "cache": cache}


def evaluate_on(trained: dict[str, Path], out: Path, *overrides: str):
    """``python evaluate.py ckpt=<A's model> <overrides>``, in process."""
    from prediflow.tasks.evaluate import run

    cfg = compose_cfg(
        "evaluate",
        [
            f"ckpt={trained['model']}",
            f"paths.output_dir={out}",
            f"paths.cache_dir={trained['cache']}",
            "n=2",
            "m=1",
            *overrides,
        ],
    )
    return run(cfg)


def test_other_folder_of_the_same_layout_is_evaluated_on_every_window(
    trained, tmp_path, caplog
) -> None:
    # B: the same layout, other motion, and splits that differ from A's (no train trial at all).
    trials = toy_trials(
        seconds=(4.0, 5.0, 2.0, 3.5), splits=("test", "val", "test", "test"), seed=7
    )
    save_trial_dir(trials, tmp_path / "B")
    with caplog.at_level(logging.WARNING, logger="prediflow.tasks.evaluate"):
        metrics, objects = evaluate_on(
            trained,
            tmp_path / "eval",
            "data=npz",
            f"data.source.root={tmp_path / 'B'}",
            "splits=[all]",
        )
    assert any("the data differ" in r.getMessage() for r in caplog.records)
    on_disk = read_metrics(tmp_path / "eval" / "metrics.json")
    assert set(on_disk) <= set(TOP_LEVEL_KEYS)
    data = on_disk["data"]
    assert data["same_as_training"] is False and "differ" in data["note"]
    assert data["root"] == str((tmp_path / "B").resolve())
    assert data["trained_on"]["name"] == "npz"
    assert data["signature"] != data["trained_on"]["signature"]
    # Every window of every trial, whatever its split (the 2 s trial is shorter than a window).
    expected = n_windows(trials, 60.0)
    assert data["windows"] == {"all": expected} and data["trials"] == {"all": 4}
    assert len(objects["datamodule"].eval_dataset("all")) == expected == 4 + 6 + 0 + 3
    assert on_disk["all"]["ade_best"] > 0
    assert "val" not in on_disk and "test" not in on_disk
    assert "knn" not in on_disk["baselines"]  # fitted on data the model never saw: skipped


def test_a_folder_without_test_trials_is_evaluated_with_its_baselines(trained, tmp_path) -> None:
    save_trial_dir(toy_trials(seed=5, splits=("train",) * 5), tmp_path / "B")
    metrics, _ = evaluate_on(
        trained, tmp_path, "data=npz", f"data.source.root={tmp_path / 'B'}", "splits=[all]"
    )
    assert metrics["data"]["windows"] == {"all": n_windows(toy_trials(), 60.0)}
    assert metrics["timing"]["total_s"] > 0
    assert metrics["baselines"]["last_frame"]["all"]["ade_best"] > 0


def test_the_training_folder_itself_is_the_same_data(trained, tmp_path) -> None:
    metrics, _ = evaluate_on(
        trained,
        tmp_path,
        "data=npz",
        f"data.source.root={trained['root'] / 'A'}",
        "splits=[test]",
    )
    assert metrics["data"]["same_as_training"] is True and metrics["data"]["note"] is None
    assert metrics["test"]["ade_best"] > 0


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        (
            {"n_joints": 5},
            r"\(different joint count\): the model expects 4 joints, 3 keypoints at 60 Hz "
            r".*; data=npz \(.*C\) has 5 joints, 3 keypoints at 60 Hz",
        ),
        (
            {"fps": 30.0},
            r"\(different frame rate, observation length, prediction length\): the model "
            r"expects 4 joints, 3 keypoints at 60 Hz \(windows of 30 \+ 120 frames, .*\); "
            r"data=npz \(.*C\) has 4 joints, 3 keypoints at 30 Hz \(windows of 15 \+ 60 frames",
        ),
        ({"n_keypoints": 2}, r"\(different keypoint count\)"),
    ],
)
def test_another_layout_is_refused_naming_what_differs(trained, tmp_path, layout, message) -> None:
    save_trial_dir(toy_trials(**layout, seed=3), tmp_path / "C")
    with pytest.raises(ValueError, match=message):
        evaluate_on(
            trained, tmp_path, "data=npz", f"data.source.root={tmp_path / 'C'}", "splits=[all]"
        )


def test_other_data_without_data_group_is_still_refused(trained, tmp_path) -> None:
    """``dataset=`` means the model's own data: a signature mismatch is refused, with the hint."""
    with pytest.raises(ValueError, match=r"reads a folder.*data=npz data\.source\.root=DIR"):
        evaluate_on(trained, tmp_path, "dataset=npz")


def test_unknown_split_is_refused(trained, tmp_path) -> None:
    with pytest.raises(ValueError, match=r"splits=\['train'\]: give one or more of"):
        evaluate_on(trained, tmp_path, "splits=[train]")


def test_cached_predictor_is_refused_for_training_on_other_data(trained, tmp_path) -> None:
    """Reusing the predictor trained on A to train a refiner on B is refused (its signature)."""
    from prediflow.tasks.train import run

    cached = sorted((trained["cache"] / "predictors").glob("*.pt"))
    assert cached, "training on A cached its predictor"
    save_trial_dir(toy_trials(seed=11), tmp_path / "B")
    cfg = compose_cfg(
        "train",
        [
            *tiny_overrides(tmp_path / "out", trained["cache"]),
            *NPZ,
            f"data.source.root={tmp_path / 'B'}",
            f"predictor.ckpt={cached[-1]}",
        ],
    )
    with pytest.raises(ValueError, match="was trained on data with signature"):
        run(cfg)


def test_handover_include_variation_needs_no_plus() -> None:
    overrides = ["ckpt=x", "data=handover", "data.source.include_variation=true"]
    cfg = compose_cfg("evaluate", overrides)
    assert cfg.data.source.include_variation is True
    cfg = compose_cfg("train", ["data=handover"])
    assert cfg.data.source.include_variation is False
