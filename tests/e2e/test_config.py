"""Every config composes; the six refiner x robot_cond combos instantiate; bad configs fail."""

from __future__ import annotations

import pytest
from hydra.utils import instantiate

from prediflow.models.build import build_refiner_net
from prediflow.tasks.common import check_run_config
from tests.conftest import CONF, compose_cfg, tiny_overrides

COMBOS = [(r, c) for r in ("flow", "det", "gcn") for c in (True, False)]


@pytest.mark.parametrize(
    "experiment", sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
)
@pytest.mark.parametrize("task", ["train", "pretrain"])
def test_every_experiment_composes_and_instantiates(task: str, experiment: str, tmp_path) -> None:
    """Each experiment composes, and what it composes builds: its data module, its predictor
    (and SwiftDiff's teacher) and, for train, its refiner, at size=tiny (sizes are their own
    group, so the experiment's recipe and data are kept)."""
    from prediflow.bench.latency import data_dims
    from prediflow.models.build import build_predictor_net

    cfg = compose_cfg(task, [f"experiment={experiment}", f"paths.output_dir={tmp_path}"])
    assert cfg.data.n_dct == 20
    assert cfg.predictor.net._target_.startswith("prediflow.models.predictors.")
    tiny = compose_cfg(
        task, [f"experiment={experiment}", "size=tiny", f"paths.output_dir={tmp_path}"]
    )
    dm = instantiate(tiny.data)  # built, not set up: no data is generated or read
    assert dm.samples_per_epoch == cfg.data.samples_per_epoch
    dims = data_dims(tiny.data)
    net = build_predictor_net(tiny.predictor, dims)
    assert net.dim == 3 * dims["n_joints"]
    if "teacher" in tiny.predictor:
        assert build_predictor_net(tiny.predictor.teacher, dims).dim == net.dim
    if task == "train":
        check_run_config(tiny)
        refiner = build_refiner_net(tiny.refiner, dims, bool(tiny.robot_cond))
        assert (refiner.robot_dim is not None) == bool(tiny.robot_cond)


@pytest.mark.parametrize("predictor", ["swiftdiff", "transfusion", "humanmac", "dlow"])
def test_every_predictor_composes_and_builds(predictor: str, tmp_path) -> None:
    from prediflow.models.build import build_predictor_net

    cfg = compose_cfg(
        "pretrain", [f"predictor={predictor}", "experiment=tiny", f"paths.output_dir={tmp_path}"]
    )
    net = build_predictor_net(
        cfg.predictor, {"t_obs": 30, "t_pred": 120, "n_dct": 20, "n_joints": 21}
    )
    assert net.dim == 63


@pytest.mark.parametrize(("refiner", "robot_cond"), COMBOS)
def test_six_combinations_instantiate(refiner: str, robot_cond: bool, tmp_path) -> None:
    cfg = compose_cfg(
        "train",
        [
            *tiny_overrides(tmp_path, tmp_path / "c"),
            f"refiner={refiner}",
            f"robot_cond={robot_cond}",
        ],
    )
    check_run_config(cfg)
    dims = {"t_obs": 30, "t_pred": 120, "n_dct": 20, "n_joints": 24, "n_keypoints": 8}
    net = build_refiner_net(cfg.refiner, dims, robot_cond)
    assert (net.robot_dim is not None) == robot_cond
    trainer = instantiate(cfg.trainer, logger=False)
    assert trainer.max_epochs == 1


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["data=bvh", "robot_cond=true"], "no robot/partner stream"),
        (["eval.n=0"], "eval.n must be >= 1"),
        (["eval.m=0"], "eval.m must be >= 1"),
        (["agg=median"], "agg must be"),
    ],
)
def test_bad_configs_fail_early(overrides: list[str], message: str, tmp_path) -> None:
    cfg = compose_cfg("train", [*tiny_overrides(tmp_path, tmp_path / "c"), *overrides])
    with pytest.raises(ValueError, match=message):
        check_run_config(cfg)


def test_threads_setting_is_applied_and_checked() -> None:
    import torch
    from omegaconf import OmegaConf

    from prediflow.tasks.common import apply_threads

    before = torch.get_num_threads()
    try:
        apply_threads(OmegaConf.create({"threads": 1}))
        assert torch.get_num_threads() == 1
        apply_threads(OmegaConf.create({"threads": None}))  # leaves it alone
        assert torch.get_num_threads() == 1
        for bad in (0, -2, 1.5, True, "2"):
            with pytest.raises(ValueError, match="threads must be a positive integer"):
                apply_threads(OmegaConf.create({"threads": bad}))
    finally:
        torch.set_num_threads(before)


def test_reproduce_cpu_trains_every_parameterisation_besides_the_recipe_default() -> None:
    """scripts/reproduce_cpu.sh's variant loop covers eps, v and x0 together with the CPU
    recipe's own default (trained by the main rows), and never retrains that default: a variant
    equal to it would be a cached duplicate row, and the parameterisation it replaces missing."""
    import re

    script = (CONF.parent / "scripts" / "reproduce_cpu.sh").read_text()
    loops = re.findall(r"^for P in ([\w ]+); do$", script, flags=re.M)
    assert len(loops) == 1, loops
    variants = loops[0].split()
    cfg = compose_cfg("pretrain", ["experiment=cpu"])
    for family in ("transfusion", "humanmac"):
        default = cfg.recipe[family].prediction
        assert default not in variants, (family, default, variants)
        assert sorted([default, *variants]) == ["eps", "v", "x0"], (family, default, variants)


def test_cpu_recipe_stops_each_predictor_stage_on_its_own_metric() -> None:
    """experiment=cpu: the teacher and the diffusion predictors trained on data stop on the ADE
    of their val sample mean, the distilled student on its val distillation loss; no plateau
    stop (all epochs) without the experiment. (DLow's stages train fixed epochs.)"""
    monitors = {}
    for predictor in ("swiftdiff", "swiftdiff_data", "transfusion", "humanmac"):
        cfg = compose_cfg("pretrain", ["experiment=cpu", f"predictor={predictor}"])
        monitors[predictor] = cfg.predictor.train.plateau.monitor
        if predictor == "swiftdiff":
            monitors["teacher"] = cfg.predictor.teacher.train.plateau.monitor
        assert compose_cfg("pretrain", [f"predictor={predictor}"]).predictor.train.plateau is None
    assert monitors.pop("swiftdiff") == "val/loss"
    assert set(monitors.values()) == {"val/ade_mean"}, monitors


def test_reproduce_cpu_stops_humanmac_on_its_val_median_and_leaves_dlow_alone() -> None:
    """The zoo line of scripts/reproduce_cpu.sh stops HumanMAC on its val median (docs/results.md
    "Stop 23"); the same override leaves DLow's config (fixed epochs) as it is."""
    from omegaconf import OmegaConf

    script = (CONF.parent / "scripts" / "reproduce_cpu.sh").read_text().replace("\\\n", " ")
    line = next(ln for ln in script.splitlines() if "predictor=humanmac,dlow" in ln)
    override = "predictor_plateau_stop.monitor=val/ade_median"
    assert override in line.split()
    human = compose_cfg("pretrain", ["experiment=cpu", "predictor=humanmac", override])
    assert human.predictor.train.plateau.monitor == "val/ade_median"

    def dlow(*over: str) -> dict:
        cfg = compose_cfg("pretrain", ["experiment=cpu", "predictor=dlow", *over])
        return OmegaConf.to_container(cfg.predictor, resolve=True)

    assert dlow(override) == dlow()


def test_size_cpu_wide_widens_only_the_predictor() -> None:
    """size=cpu_wide is size=cpu with the latent-384 predictor of docs/results.md "Stop 22",
    spelt as those overrides were, so the models cached by the study's runs are the ones reused."""
    from omegaconf import OmegaConf

    def plain(overrides: list[str]) -> dict:
        cfg = compose_cfg("train", ["experiment=cpu", *overrides])
        return {k: OmegaConf.to_container(cfg[k], resolve=True) for k in ("size", "predictor")}

    wide = plain(["size=cpu_wide"])
    spelt = plain(
        ["size.transfusion.latent=384", "size.transfusion.ff_dim=768", "size.swiftdiff.latent=384"]
    )
    cpu = plain([])
    assert wide["size"] == spelt["size"] and wide["predictor"] == spelt["predictor"]
    changed = {k for k in cpu["size"] if cpu["size"][k] != wide["size"][k]}
    assert changed == {"transfusion", "swiftdiff"}  # the refiners, HumanMAC and DLow as in cpu
