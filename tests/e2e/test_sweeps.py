"""Every named sweep of sweeps/ composes with the script that runs it, and sweeps what it says."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from tests.conftest import compose_cfg

SWEEPS = Path(__file__).resolve().parents[2] / "sweeps"

#: (group, name) -> (script config, overrides the script needs, swept keys).
RUNS: dict[tuple[str, str], tuple[str, list[str], set[str]]] = {
    ("sweep", "refiners"): ("train", ["experiment=cpu"], {"refiner", "robot_cond"}),
    ("sweep", "seeds"): ("train", ["experiment=cpu"], {"refiner", "robot_cond", "seed"}),
    ("sweep", "handover"): (
        "train",
        ["experiment=handover_cpu"],
        {"refiner", "robot_cond", "seed"},
    ),
    ("sweep", "flow_steps"): (
        "train",
        ["experiment=cpu"],
        {"refiner", "agg", "refiner.net.n_steps"},
    ),
    ("sweep", "predictors"): ("pretrain", ["experiment=cpu"], {"predictor"}),
    ("sweep", "aggregation"): ("evaluate", ["ckpt=model.pt"], {"agg"}),
    ("hparams_search", "alpha_depth"): (
        "train",
        ["experiment=cpu"],
        {"optim.alpha_scale", "size.refiner.depth"},
    ),
    ("hparams_search", "alpha_depth_grid"): (
        "train",
        ["experiment=cpu"],
        {"optim.alpha_scale", "size.refiner.depth"},
    ),
    ("hparams_search", "swiftdiff_optuna"): (
        "pretrain",
        ["experiment=cpu"],
        {"size.swiftdiff.depth", "size.swiftdiff.latent", "predictor.train.lr"},
    ),
}


def test_every_sweep_on_disk_is_in_the_table() -> None:
    on_disk = {(p.parent.name, p.stem) for p in SWEEPS.glob("*/*.yaml")}
    assert on_disk == set(RUNS), "add the new sweep to RUNS (and sweeps/README.md)"


@pytest.mark.parametrize(("group", "name"), sorted(RUNS))
def test_named_sweep_composes_and_sweeps_existing_keys(group: str, name: str, tmp_path) -> None:
    task, overrides, swept = RUNS[(group, name)]
    cfg = compose_cfg(task, [f"{group}={name}", *overrides, f"paths.output_dir={tmp_path}"])
    assert cfg.hydra.mode.name == "MULTIRUN"
    params = OmegaConf.to_container(cfg.hydra.sweeper.params)
    assert set(params) == swept
    choices = cfg.hydra.runtime.choices
    for key in params:
        # a config group choice, or a key of the composed job config
        assert key in choices or OmegaConf.select(cfg, key, default="<absent>") != "<absent>", key


def test_aggregation_reevaluates_instead_of_retraining() -> None:
    cfg = compose_cfg("evaluate", ["sweep=aggregation", "ckpt=model.pt"])
    assert cfg.task_name == "evaluate"
    assert str(cfg.hydra.sweeper.params.agg).split(",") == ["mean", "all"]


def test_handover_sweep_is_the_six_refiner_runs_at_each_seed_on_handover(tmp_path) -> None:
    cfg = compose_cfg(
        "train", ["sweep=handover", "experiment=handover_cpu", f"paths.output_dir={tmp_path}"]
    )
    params = {k: str(v).split(",") for k, v in cfg.hydra.sweeper.params.items()}
    assert params == {
        "refiner": ["flow", "det", "gcn"],
        "robot_cond": ["true", "false"],
        "seed": ["0", "1"],
    }
    assert cfg.data.name == "handover" and list(cfg.eval.splits) == ["val", "test", "ood"]
    assert cfg.data.source.variation_split == "ood" and cfg.data.source.phases is True
