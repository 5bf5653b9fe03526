"""The ``ood`` split end to end (issue #16): trained never, evaluated with ``eval.splits``.

A synthetic npz folder with train / val / test trials and two ``ood`` trials: a tiny run with
``eval.splits=[val,test,ood]`` scores the ood windows with their baselines, ``evaluate.py
splits=[ood]`` re-scores them, the report builds its tables from them; data without ood trials
are refused before any training (train) or any scoring (evaluate), with the hint.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from prediflow.data.trial import save_trial_dir
from prediflow.report.schema import TOP_LEVEL_KEYS, read_metrics
from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import NPZ, n_windows, toy_trials

SPLITS = ("train", "train", "train", "val", "test", "ood", "ood")
SECONDS = (6.0, 6.0, 5.0, 4.0, 3.0, 4.0, 3.0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A tiny model trained on a folder with two ood trials, evaluated on val, test and ood."""
    from prediflow.tasks.train import run

    root = tmp_path_factory.mktemp("ood")
    save_trial_dir(toy_trials(seconds=SECONDS, splits=SPLITS), root / "data")
    cache, out = root / "cache", root / "train"
    overrides = [*tiny_overrides(out, cache), *NPZ, f"data.source.root={root / 'data'}"]
    metrics, objects = run(compose_cfg("train", [*overrides, "eval.splits=[val,test,ood]"]))
    return {
        "root": root,
        "out": out,
        "cache": cache,
        "metrics": metrics,
        "dm": objects["datamodule"],
        "overrides": overrides,
    }


def test_ood_windows_are_scored_and_never_trained_on(trained) -> None:
    dm = trained["dm"]
    ood = [t for t in dm.load_trials() if t.split == "ood"]
    assert [t.trial_id for t in dm.split_trials("ood")] == [t.trial_id for t in ood]
    assert not {t.trial_id for t in dm.split_trials("train")} & {t.trial_id for t in ood}
    assert len(dm.eval_dataset("ood")) == n_windows(ood, 60.0) == 4 + 2  # 4 s and 3 s trials
    on_disk = read_metrics(trained["out"] / "metrics.json")
    assert set(on_disk) <= set(TOP_LEVEL_KEYS)
    assert on_disk["ood"]["ade_best"] > 0 and on_disk["test"]["ade_best"] > 0
    # the baselines' ood numbers sit under their split's name, as val's do
    assert on_disk["baselines"]["predictor"]["ood"]["ade_best"] > 0
    assert on_disk["baselines"]["last_frame"]["ood"]["ade_best"] > 0


def test_evaluate_rescores_the_ood_split(trained, tmp_path) -> None:
    from prediflow.tasks.evaluate import run

    model = trained["out"] / "checkpoints" / "prediflow.pt"
    cfg = compose_cfg(
        "evaluate",
        [
            f"ckpt={model}",
            f"paths.output_dir={tmp_path}",
            f"paths.cache_dir={trained['cache']}",
            "n=2",
            "m=1",
            "data=npz",  # a folder's model file names no folder: the training folder itself
            f"data.source.root={trained['root'] / 'data'}",
            "splits=[ood]",
        ],
    )
    metrics, _ = run(cfg)
    assert set(metrics) >= {"ood", "baselines", "data"} and "test" not in metrics
    assert metrics["data"]["windows"] == {"ood": 6} and metrics["data"]["same_as_training"]


def test_report_builds_the_ood_tables(trained, tmp_path) -> None:
    from prediflow.report.__main__ import main

    assert main([str(trained["out"]), "--split", "ood", "--no-plot", "--out", str(tmp_path)]) == 0
    lines = (tmp_path / "tables.md").read_text().splitlines()
    row = next(line for line in lines if line.startswith("| SwiftDiff + PrediFlow |"))
    ood = trained["metrics"]["ood"]  # Table II's row: the ood numbers, not test's
    assert f"{ood['ade_best']:.3f} / {ood['ade_median']:.3f} / {ood['ade_worst']:.3f}" in row


def test_training_without_ood_trials_is_refused_before_it_starts(trained, tmp_path) -> None:
    from prediflow.tasks.common import setup_data

    save_trial_dir(toy_trials(), tmp_path / "plain")
    overrides = [*tiny_overrides(tmp_path, trained["cache"]), *NPZ]
    cfg = compose_cfg(
        "train",
        [*overrides, f"data.source.root={tmp_path / 'plain'}", "eval.splits=[val,test,ood]"],
    )
    with pytest.raises(ValueError, match=r"has no 'ood' trials \(.*variation_split=ood"):
        setup_data(cfg)
    cfg = compose_cfg("train", [*trained["overrides"], "eval.splits=[val,heldout]"])
    with pytest.raises(ValueError, match=r"eval.splits=\['val', 'heldout'\]: give one or more"):
        setup_data(cfg)


def test_evaluate_refuses_ood_on_data_without_it(trained, tmp_path) -> None:
    from prediflow.tasks.evaluate import run

    save_trial_dir(toy_trials(seed=3), tmp_path / "plain")
    cfg = compose_cfg(
        "evaluate",
        [
            f"ckpt={trained['out'] / 'checkpoints' / 'prediflow.pt'}",
            f"paths.output_dir={tmp_path / 'eval'}",
            f"paths.cache_dir={trained['cache']}",
            "data=npz",
            f"data.source.root={tmp_path / 'plain'}",
            "splits=[ood]",
        ],
    )
    with pytest.raises(ValueError, match=r"has no 'ood' trials \(.*include_variation=true"):
        run(cfg)
