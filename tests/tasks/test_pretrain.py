"""Each predictor of the zoo trains (one batch) and evaluates through ``pretrain.run``."""

from __future__ import annotations

import pytest

from prediflow.modelfile import load_model_file
from prediflow.report.schema import TOP_LEVEL_KEYS, read_metrics
from tests.conftest import compose_cfg, tiny_overrides


@pytest.mark.parametrize("predictor", ["transfusion", "humanmac", "dlow", "swiftdiff"])
def test_pretrain_fast_dev_run(predictor: str, tmp_path, cache_dir) -> None:
    from prediflow.tasks.pretrain import run

    cfg = compose_cfg(
        "pretrain",
        [
            *tiny_overrides(tmp_path, cache_dir / predictor),
            f"predictor={predictor}",
            "+trainer.fast_dev_run=true",
        ],
    )
    metrics, _ = run(cfg)
    assert metrics["config"]["predictor"] == predictor
    blob = load_model_file(tmp_path / "checkpoints" / "predictor.pt")
    assert blob["kind"] == "predictor" and blob["config"]["predictor"]["name"] == predictor


def test_pretrain_writes_metrics_schema(tmp_path, cache_dir) -> None:
    from prediflow.tasks.pretrain import run

    cfg = compose_cfg(
        "pretrain",
        [
            *tiny_overrides(tmp_path, cache_dir),
            "predictor=transfusion",
            "recipe.transfusion.prediction=v",
        ],
    )
    run(cfg)
    m = read_metrics(tmp_path / "metrics.json")
    assert set(m) <= set(TOP_LEVEL_KEYS)
    assert m["config"]["refiner"] == "none" and m["config"]["predictor"] == "transfusion"
    assert m["config"]["prediction"] == "v"
    assert {"predictor_s", "device"} <= set(m["timing"])
    assert m["test"]["ade_best"] <= m["test"]["ade_median"] <= m["test"]["ade_worst"]


def test_diffusion_prediction_of_each_training_route() -> None:
    from prediflow.models.build import diffusion_prediction

    for name in ("transfusion", "swiftdiff", "dlow"):
        for prediction in ("eps", "v"):
            pcfg = compose_cfg(
                "pretrain",
                [
                    f"predictor={name}",
                    "size=tiny",
                    "recipe=tiny",
                    f"recipe.transfusion.prediction={prediction}",
                ],
            ).predictor
            # SwiftDiff distilled learns from its TransFusion teacher; DLow is no diffusion model.
            assert diffusion_prediction(pcfg) == (None if name == "dlow" else prediction)
    direct = compose_cfg("pretrain", ["predictor=swiftdiff", "predictor.train.mode=data"])
    assert diffusion_prediction(direct.predictor) is None
    assert (
        diffusion_prediction(compose_cfg("pretrain", ["predictor=swiftdiff_data"]).predictor)
        is None
    )


def test_train_runs_record_how_their_predictor_was_trained() -> None:
    """train.py's runs (refiner=none included) name their predictor's route and
    parameterisation as pretrain.py's do (above), so the report labels one predictor one way."""
    from prediflow.tasks.scoring import run_summary

    cpu = run_summary(compose_cfg("train", ["experiment=cpu", "refiner=none"]))
    assert (cpu["train_mode"], cpu["prediction"]) == ("distill", "x0")  # the x0 teacher
    v = compose_cfg("train", ["experiment=cpu", "recipe.transfusion.prediction=v"])
    assert run_summary(v)["prediction"] == "v"
    data = run_summary(compose_cfg("train", ["experiment=cpu", "predictor=swiftdiff_data"]))
    assert (data["train_mode"], data["prediction"]) == ("data", None)


def test_runs_record_their_networks_widths() -> None:
    """size=cpu and size=cpu_wide runs name their predictor's and teacher's widths, so the report
    keeps them apart; DLow has no latent width and a student trained on data no teacher."""
    from prediflow.tasks.scoring import run_summary

    def widths(*over: str) -> tuple:
        summary = run_summary(compose_cfg("train", ["experiment=cpu", *over]))
        return summary["predictor_latent"], summary["teacher_latent"]

    assert widths() == (128, 128)
    assert widths("size=cpu_wide") == (384, 384)
    assert widths("predictor=swiftdiff_data") == (128, None)
    assert widths("predictor=dlow", "refiner=none") == (None, None)


def test_swiftdiff_data_is_the_student_trained_on_data_with_its_own_schedule() -> None:
    from omegaconf import OmegaConf

    data = compose_cfg("pretrain", ["predictor=swiftdiff_data", "recipe=cpu"])
    distil = compose_cfg("pretrain", ["predictor=swiftdiff", "recipe=cpu"])
    assert data.predictor.name == "swiftdiff" and data.predictor.train.mode == "data"
    assert OmegaConf.to_container(data.predictor.net, resolve=True) == OmegaConf.to_container(
        distil.predictor.net, resolve=True
    )
    assert data.predictor.train.max_epochs == data.recipe.swiftdiff.data_epochs
    assert data.predictor.train.lr == data.recipe.swiftdiff.data_lr  # not the distillation lr
    assert distil.predictor.train.lr == distil.recipe.swiftdiff.lr != data.predictor.train.lr
    # the teacher-target bank is a distillation thing: the data student has none
    assert data.predictor.train.target_bank is None
    assert distil.predictor.train.target_bank == distil.recipe.swiftdiff.target_bank > 0


def test_cache_key_follows_the_training_recipe_not_the_seed(tmp_path) -> None:
    from types import SimpleNamespace

    from prediflow.tasks.store import predictor_cache_path, training_recipe

    def dm(**kw):
        base = {"samples_per_epoch": 8192, "batch_size": 256, "augment_p": {"p_rotate": 0.5}}
        return SimpleNamespace(**(base | kw))

    pcfg = {"name": "transfusion", "ckpt": "auto", "net": {"latent": 128}}

    def path(d, cfg=pcfg):
        return predictor_cache_path(cfg, tmp_path, "sig", training_recipe(d))

    ref = path(dm())
    assert ref == path(dm(seed=1)), "the seed must not retrain the cached predictor"
    assert ref == path(dm(), pcfg | {"ckpt": None}), "ckpt is not part of the key"
    assert ref.name.startswith("transfusion-sig-")
    for change in ({"batch_size": 64}, {"samples_per_epoch": 50_000}, {"augment_p": {}}):
        assert path(dm(**change)) != ref, change
    assert path(dm(), pcfg | {"net": {"latent": 64}}) != ref


def test_a_null_predictor_seed_keeps_the_old_cache_key_and_an_integer_one_is_keyed(
    tmp_path,
) -> None:
    from prediflow.tasks.store import predictor_cache_path

    teacher = {"name": "transfusion", "ckpt": "auto", "net": {"latent": 128}}
    student = {"name": "swiftdiff", "ckpt": "auto", "net": {"latent": 64}, "teacher": teacher}

    def path(cfg):
        return predictor_cache_path(cfg, tmp_path, "sig")

    legacy = path(student)  # a config from before predictor.seed existed
    null = student | {"seed": None, "teacher": teacher | {"seed": None}}
    assert path(null) == legacy, "seed: null (also the teacher's) must keep the cached files"
    one = student | {"seed": 1, "teacher": teacher | {"seed": 1}}
    two = student | {"seed": 2, "teacher": teacher | {"seed": 2}}
    assert len({legacy, path(one), path(two)}) == 3


def test_a_predictor_seed_decides_the_predictor_whatever_the_run_seed(tmp_path) -> None:
    """``predictor.seed`` fixes the initial weights and the training windows of the predictor;
    the run's own seed then changes nothing, and the data module gets its seed back."""
    import torch
    from omegaconf import OmegaConf

    from prediflow.tasks.common import setup_data
    from prediflow.tasks.pretrain import train_predictor

    def trained(run_seed: int, pseed: int | None) -> dict:
        cfg = compose_cfg(
            "pretrain",
            [
                *tiny_overrides(tmp_path, tmp_path / "cache"),
                "predictor=transfusion",
                "+trainer.fast_dev_run=true",
                f"seed={run_seed}",
                f"predictor.seed={'null' if pseed is None else pseed}",
            ],
        )
        dm = setup_data(cfg)
        pcfg = OmegaConf.to_container(cfg.predictor, resolve=True)
        net = train_predictor(pcfg, cfg, dm, tmp_path / f"out{run_seed}_{pseed}")
        assert dm.seed == run_seed, "the data module keeps the run's seed"
        return {k: v.clone() for k, v in net.state_dict().items()}

    def same(a: dict, b: dict) -> bool:
        return all(torch.equal(a[k], b[k]) for k in a)

    a, b = trained(0, 1), trained(3, 1)
    assert same(a, b), "predictor.seed=1 must give the same predictor in runs of seed 0 and 3"
    assert not same(a, trained(0, 2))
    assert not same(trained(0, None), trained(3, None)), "without it, the run's seed decides"


def test_a_predictor_seed_must_be_an_integer() -> None:
    from prediflow.models.build import predictor_seed

    assert predictor_seed({"seed": None}) is None and predictor_seed({"seed": 4}) == 4
    for bad in ("1", 1.5, True):
        with pytest.raises(ValueError, match="predictor.seed"):
            predictor_seed({"seed": bad})


def test_a_stage_trains_on_its_own_batch_size_and_restores_the_runs(tmp_path) -> None:
    """DLow's mapping stage trains at its own batch size; the data module gets its own back."""
    import lightning as L
    from omegaconf import OmegaConf

    from prediflow.tasks.common import setup_data
    from prediflow.tasks.pretrain import train_predictor

    cfg = compose_cfg(
        "pretrain",
        [
            *tiny_overrides(tmp_path, tmp_path / "cache"),
            "predictor=dlow",
            "+trainer.fast_dev_run=true",
            "predictor.train.stages.dlow.batch_size=3",
            "predictor.train.stages.dlow.samples_per_epoch=6",
        ],
    )
    dm = setup_data(cfg)
    run_batch, run_samples = dm.batch_size, dm.samples_per_epoch
    assert run_batch != 3 and run_samples != 6

    class Sizes(L.Callback):
        def __init__(self) -> None:
            self.seen: list[int] = []

        def on_train_batch_start(self, trainer, module, batch, batch_idx) -> None:
            self.seen.append(batch["human"].shape[0])

    sizes = Sizes()
    pcfg = OmegaConf.to_container(cfg.predictor, resolve=True)
    train_predictor(pcfg, cfg, dm, tmp_path / "out", callbacks=[sizes])
    assert sizes.seen == [run_batch, 3]  # one batch per stage: the VAE's, then the mapping's
    assert (dm.batch_size, dm.samples_per_epoch) == (run_batch, run_samples)


def test_dlow_stages_follow_the_anchor_at_paper_size() -> None:
    """docs/design.md §10: VAE epochs of 5000 windows; mapping: 1000, batch 32, Adam 1e-4."""
    stages = compose_cfg("pretrain", ["predictor=dlow", "experiment=paper"]).predictor.train.stages
    assert stages.vae.samples_per_epoch == 5000 and stages.vae.lr == 1.0e-3
    assert (stages.dlow.samples_per_epoch, stages.dlow.batch_size) == (1000, 32)
    assert stages.dlow.lr == 1.0e-4
    cpu = compose_cfg("pretrain", ["predictor=dlow", "experiment=cpu"]).predictor.train.stages
    assert cpu.vae.samples_per_epoch is None and cpu.dlow.samples_per_epoch is None  # the run's
