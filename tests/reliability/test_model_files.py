"""Model files hold data, never code: crafted files reach no callable on any loading route."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import torch

from prediflow.modelfile import load_model_file, save_model_file
from prediflow.models.build import build_predictor_net, build_refiner_net, dims_of, plain
from prediflow.models.registry import build_net, resolve_net
from prediflow.pipeline import load_pipeline
from tests.conftest import compose_cfg, tiny_overrides


def write_text_payload(victim: Path, text: str = "pwned") -> dict[str, Any]:
    """Hydra config that, if instantiated, writes ``text`` into ``victim`` (nested targets)."""
    return {
        "_target_": "pathlib.Path.write_text",
        "_args_": [{"_target_": "pathlib.Path", "_args_": [str(victim)]}, text],
    }


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, cache_dir):
    """A tiny run config, its data module and an untrained pipeline model file."""
    tmp = tmp_path_factory.mktemp("model_files")
    cfg = compose_cfg("train", tiny_overrides(tmp, cache_dir))
    from prediflow.tasks.common import setup_data

    dm = setup_data(cfg)
    dims = dims_of(dm)
    predictor = build_predictor_net(cfg.predictor, dims)
    refiner = build_refiner_net(cfg.refiner, dims, True)
    refiner.set_alpha(1.0)
    path = save_model_file(
        tmp / "good.pt", "pipeline", plain(cfg), dm.signature(), dims, predictor, refiner
    )
    return {"cfg": cfg, "dm": dm, "path": path, "tmp": tmp}


def crafted(tiny: dict, tmp: Path, edit) -> Path:  # noqa: ANN001
    """A copy of the good model file with ``edit(config)`` applied to its stored config."""
    blob = torch.load(tiny["path"], weights_only=True)
    blob = copy.deepcopy(blob)
    edit(blob["config"])
    out = tmp / "crafted.pt"
    torch.save(blob, out)
    return out


def set_in(cfg: dict, dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    for key in parents:
        cfg = cfg[key]
    cfg[last] = value


NET_ROUTES = ["predictor.net", "refiner.net", "predictor.net.latent", "refiner.net.depth"]


@pytest.mark.parametrize("where", NET_ROUTES)
def test_load_pipeline_never_calls_a_stored_target(tiny, tmp_path, where: str) -> None:
    victim = tmp_path / "victim.txt"
    path = crafted(tiny, tmp_path, lambda c: set_in(c, where, write_text_payload(victim)))
    with pytest.raises(ValueError, match="not a registered|plain value|special key"):
        load_pipeline(path)
    assert not victim.exists()


@pytest.mark.parametrize(
    "target", ["builtins.open", "torch.load", "numpy.load", "os.system", "pathlib.Path"]
)
def test_unregistered_targets_are_refused_by_name(tiny, tmp_path, target: str) -> None:
    def edit(c: dict) -> None:
        c["predictor"]["net"]["_target_"] = target

    path = crafted(tiny, tmp_path, edit)
    with pytest.raises(ValueError, match=f"_target_='{target}' is not a registered"):
        load_pipeline(path)


def test_load_predictor_file_never_calls_a_stored_target(tiny, tmp_path) -> None:
    from prediflow.tasks.store import load_predictor_file

    victim = tmp_path / "victim.txt"
    path = crafted(
        tiny, tmp_path, lambda c: set_in(c, "predictor.net", write_text_payload(victim))
    )
    with pytest.raises(ValueError, match="not a registered"):
        load_predictor_file(path, tiny["dm"])
    assert not victim.exists()


def test_cached_stage_never_calls_a_stored_target(tiny, tmp_path) -> None:
    """A crafted file planted where the one-step teacher's cache entry lives."""
    from omegaconf import OmegaConf

    from prediflow.tasks.store import cached_stage, predictor_cache_path, training_recipe

    victim = tmp_path / "victim.txt"
    cfg = OmegaConf.merge(tiny["cfg"], {"paths": {"cache_dir": str(tmp_path / "cache")}})
    dm = tiny["dm"]
    arch = plain(tiny["cfg"].predictor.teacher)
    key_cfg = {"teacher": arch, "stage": "one_step_teacher", "train": None}
    name = f"{arch['name']}_one_step_teacher"
    planted = predictor_cache_path(
        {"name": name, **key_cfg}, cfg.paths.cache_dir, dm.signature(), training_recipe(dm)
    )
    teacher = build_predictor_net(arch, dims_of(dm))
    evil_arch = dict(arch, net=write_text_payload(victim))
    save_model_file(
        planted, "predictor", {"predictor": evil_arch}, dm.signature(), dims_of(dm), teacher
    )
    # The stage rebuilds from the *current* architecture config, so the stored one is never
    # used; the file's weights fit that architecture and load.
    built = []
    model = cached_stage(key_cfg, cfg, dm, lambda: built.append(1), arch)
    assert not built and isinstance(model, torch.nn.Module)
    assert not victim.exists()


@pytest.mark.parametrize("where", ["data", "data.source"])
def test_evaluate_builds_data_from_this_repository(tiny, tmp_path, cache_dir, where) -> None:
    """A stored data config with a target is ignored: data comes from conf/data/<name>.yaml."""
    from prediflow.tasks.evaluate import run as evaluate

    victim = tmp_path / "victim.txt"

    def edit(c: dict) -> None:
        node = c["data"] if where == "data" else c["data"]["source"]
        node.update(_target_="pathlib.Path.write_text", _args_=[str(victim), "pwned"])

    path = crafted(tiny, tmp_path, edit)
    cfg = compose_cfg(
        "evaluate",
        [
            f"ckpt={path}",
            f"paths.output_dir={tmp_path / 'eval'}",
            f"paths.cache_dir={cache_dir}",
            "n=2",
            "m=1",
            "splits=[test]",
            "max_eval_windows=4",
        ],
    )
    metrics, _ = evaluate(cfg)
    assert not victim.exists()
    assert metrics["test"]["ade_best"] > 0


def test_evaluate_refuses_an_unknown_dataset_name(tiny, tmp_path, cache_dir) -> None:
    from prediflow.tasks.evaluate import run as evaluate

    path = crafted(tiny, tmp_path, lambda c: set_in(c, "data.name", "../../etc/passwd"))
    cfg = compose_cfg(
        "evaluate",
        [f"ckpt={path}", f"paths.output_dir={tmp_path}", f"paths.cache_dir={cache_dir}"],
    )
    with pytest.raises(ValueError, match="not one of this repository's conf/data files"):
        evaluate(cfg)


def test_interpolations_in_a_model_file_are_refused(tiny, tmp_path) -> None:
    path = crafted(tiny, tmp_path, lambda c: set_in(c, "agg", "${oc.env:HOME}"))
    with pytest.raises(ValueError, match=r"config.agg: interpolation"):
        load_model_file(path)


def test_non_tensor_state_and_bad_dims_are_refused(tiny, tmp_path) -> None:
    blob = torch.load(tiny["path"], weights_only=True)
    bad = dict(blob, dims=dict(blob["dims"], t_obs="30"))
    torch.save(bad, tmp_path / "dims.pt")
    with pytest.raises(ValueError, match="dims.t_obs"):
        load_model_file(tmp_path / "dims.pt")
    bad = dict(blob, predictor={"w": [1, 2]})
    torch.save(bad, tmp_path / "state.pt")
    with pytest.raises(ValueError, match="predictor must be a state dict of tensors"):
        load_model_file(tmp_path / "state.pt")


def test_a_model_file_from_before_the_n_dct_rename_still_loads(tiny, tmp_path) -> None:
    """Files written before ``dims.n_coeffs`` was renamed ``n_dct`` give the same model."""
    blob = torch.load(tiny["path"], weights_only=True)
    dims = dict(blob["dims"])
    dims["n_coeffs"] = dims.pop("n_dct")
    torch.save(dict(blob, dims=dims), tmp_path / "legacy.pt")
    assert load_model_file(tmp_path / "legacy.pt")["dims"] == blob["dims"]
    obs = torch.randn(2, 30, tiny["dm"].n_joints, 3)
    robot = torch.randn(2, 30, dims["n_keypoints"], 3)
    got = load_pipeline(tmp_path / "legacy.pt").predict(
        obs, robot, n=2, m=1, generator=torch.Generator().manual_seed(0)
    )
    want = load_pipeline(tiny["path"]).predict(
        obs, robot, n=2, m=1, generator=torch.Generator().manual_seed(0)
    )
    assert torch.equal(got, want)
    torch.save(dict(blob, dims=dict(blob["dims"], n_coeffs=20)), tmp_path / "both.pt")
    with pytest.raises(ValueError, match="both 'n_coeffs' and its current name 'n_dct'"):
        load_model_file(tmp_path / "both.pt")


def test_lightning_checkpoint_given_as_model_file_is_named(tmp_path) -> None:
    torch.save({"pytorch-lightning_version": "2.6", "state_dict": {}}, tmp_path / "last.ckpt")
    with pytest.raises(ValueError, match="Lightning training checkpoint"):
        load_model_file(tmp_path / "last.ckpt")


# ----------------------------------------------------------------------------- registry
GOOD_REFINER = {"_target_": "prediflow.models.refiners.flow.FlowRefiner", "latent": 16}


def test_registry_builds_a_known_net_with_shapes() -> None:
    net = build_net("refiner", dict(GOOD_REFINER, depth=1), n_dct=4, dim=6, robot_dim=None)
    assert isinstance(net, torch.nn.Module)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"lattent": 16}, "FlowRefiner has no argument 'lattent'"),
        ({"_args_": [1]}, "special key '_args_'"),
        ({"_partial_": True}, "special key '_partial_'"),
        ({"latent": {"_target_": "builtins.print"}}, "refiner.net.latent must be a plain"),
        ({"latent": "big"}, "refiner.net.latent='big' does not fit"),
        ({"depth": True}, "refiner.net.depth=True does not fit"),
    ],
)
def test_registry_names_the_bad_key(extra: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        resolve_net("refiner", dict(GOOD_REFINER, **extra))


def test_registry_refuses_shape_keys_from_the_config() -> None:
    with pytest.raises(ValueError, match="come from the data's shapes"):
        build_net("refiner", dict(GOOD_REFINER, dim=6), n_dct=4, dim=6, robot_dim=None)
