"""DDP (``trainer=ddp``): one writer, one predictor training, the single-process numbers.

The unit tests check the pieces of :mod:`prediflow.lit.distributed` in-process. The slow tests
run real 2-process CPU DDP jobs (gloo) through the entry points, as a user would.

Tolerance of the DDP-vs-single-process comparison (``REL_TOL``): the two runs share the data, the
predictor file, the initial weights (rank 0's are broadcast), every global batch (DDP gives rank r
the windows r, r + 2, ... of each epoch, 16 a rank: the single run's batch of 32) and the
gradient (the mean over the global batch), so only the random draws differ: the flow noise, the
coarse samples and the residual scale alpha estimated from them. Measured on this recipe
(2 epochs, 8 steps, 2 cores): DDP and single process differ by 0.34-0.39 % on ADE and FDE
best/median/worst and 0.51 % on APD, val and test (alpha 8.95 vs 8.88), while another seed moves
the same metrics by 4-10 %. 2 % is 5x the observed difference and 2-5x below the seed spread.
At this size 8 steps move the test ADE by only ~0.1 % from the untrained refiner, so that check
guards the pipeline (data split, alpha, rank-0 evaluation) more than the optimiser; the step
count (the same global batches) and the exact re-evaluation below are the sharp checks. Rank 0's
evaluation is deterministic: a standalone evaluation of the DDP model file equals it exactly.
"""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from functools import partial
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import read_write

from prediflow.lit.distributed import (
    RANK_VARIABLES,
    RankSeed,
    accelerator_defaults,
    check_launch,
    process_rank,
    rank_seed,
    single_process,
    wait_for_rank_zero,
)
from prediflow.report.schema import read_metrics
from tests.conftest import compose_cfg, tiny_overrides
from tests.helpers import entry_env

ROOT = Path(__file__).resolve().parents[2]
CPU_DDP = ["trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2"]
REL_TOL = 0.02
KEYS = ("ade_best", "ade_median", "ade_worst", "fde_best", "fde_median", "fde_worst", "apd")


@pytest.fixture
def no_rank(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """An environment without any launcher's rank variable."""
    for key in RANK_VARIABLES:
        monkeypatch.delenv(key, raising=False)
    return monkeypatch


def ddp_cfg(tmp_path: Path, *extra: str):
    return compose_cfg("train", [*tiny_overrides(tmp_path, tmp_path / "cache"), *CPU_DDP, *extra])


# ---------------------------------------------------------------------------------- unit tests
def test_process_rank_reads_the_launchers_variables(no_rank) -> None:
    assert process_rank() == 0
    no_rank.setenv("SLURM_PROCID", "3")
    assert process_rank() == 3
    no_rank.setenv("LOCAL_RANK", "1")  # Lightning's re-executed rank, read before SLURM's
    assert process_rank() == 1
    no_rank.setenv("RANK", "5")  # torchrun's global rank comes first
    assert process_rank() == 5


def test_single_process_changes_only_the_process_count(tmp_path) -> None:
    cfg = ddp_cfg(tmp_path)
    one = single_process(cfg)
    assert (one.trainer.strategy, one.trainer.devices, one.trainer.num_nodes) == ("auto", 1, 1)
    assert one.trainer.sync_batchnorm is False
    assert one.trainer.accelerator == "cpu" and one.trainer.precision is None
    assert cfg.trainer.strategy == "ddp" and cfg.trainer.devices == 2  # the run's own is kept
    assert one.predictor == cfg.predictor and one.seed == cfg.seed
    plain = compose_cfg("train", tiny_overrides(tmp_path, tmp_path / "cache"))
    assert single_process(plain) is plain


def test_ddp_settings_follow_the_accelerator(tmp_path) -> None:
    from lightning.pytorch.strategies import DDPStrategy

    cfg = ddp_cfg(tmp_path)
    assert accelerator_defaults(cfg.trainer) == {"precision": "32-true", "sync_batchnorm": False}
    gpu = {**cfg.trainer, "accelerator": "gpu"}
    assert accelerator_defaults(gpu) == {"precision": "bf16-mixed", "sync_batchnorm": True}
    given = {**cfg.trainer, "precision": "bf16-mixed"}  # a value on the command line is kept
    assert accelerator_defaults(given) == {"sync_batchnorm": False}
    from hydra.utils import instantiate

    trainer = instantiate(cfg.trainer, **accelerator_defaults(cfg.trainer), logger=False)
    assert isinstance(trainer.strategy, DDPStrategy) and trainer.world_size == 2
    assert trainer.precision == "32-true" and trainer.strategy.root_device.type == "cpu"


def test_local_multirun_with_ddp_is_refused(tmp_path) -> None:
    from hydra.utils import instantiate

    cfg = ddp_cfg(tmp_path)
    trainer = instantiate(cfg.trainer, **accelerator_defaults(cfg.trainer), logger=False)
    check_launch(trainer)  # a single run: Lightning's launcher re-executes it correctly
    with read_write(cfg.hydra):
        cfg.hydra.mode = "MULTIRUN"
    HydraConfig.instance().set_config(cfg)
    try:
        with pytest.raises(ValueError, match="local multirun"):
            check_launch(trainer)
    finally:
        with read_write(cfg.hydra):
            cfg.hydra.mode = "RUN"
        HydraConfig.instance().set_config(cfg)


def test_wait_for_rank_zero_reads_once_the_file_is_written(tmp_path) -> None:
    target = tmp_path / "model.txt"
    lock = threading.Lock()

    def write_later() -> None:
        time.sleep(0.2)
        with lock:
            target.write_text("trained")

    writer = threading.Thread(target=write_later)
    writer.start()
    read = lambda: target.read_text() if target.is_file() else None  # noqa: E731
    assert wait_for_rank_zero(read, lambda: lock, "model", poll_s=0.01) == "trained"
    writer.join()


def test_other_ranks_never_train_a_missing_predictor(tmp_path, no_rank) -> None:
    from prediflow.tasks import pretrain

    cfg = ddp_cfg(tmp_path)
    dm = SimpleNamespace(
        signature=lambda: "sig", samples_per_epoch=64, batch_size=32, augment_p={}
    )
    reads = []

    def read(path: Path, dm: object) -> str | None:  # the cache file appears at the 3rd look
        reads.append(path)
        return "cached" if len(reads) >= 3 else None

    def train(pcfg, run_cfg, dm, out_dir):  # noqa: ANN001, ANN202
        trained.append(run_cfg)
        raise RuntimeError("trained")

    trained: list = []
    no_rank.setattr(pretrain, "read_cached", read)
    no_rank.setattr(pretrain, "train_predictor", train)
    no_rank.setattr(pretrain, "wait_for_rank_zero", partial(wait_for_rank_zero, poll_s=0.01))
    no_rank.setenv("LOCAL_RANK", "1")
    assert pretrain.obtain_predictor_from(cfg.predictor, cfg, dm) == "cached"
    assert len(reads) == 3 and not trained
    # Rank 0 trains it, in one process although the run is DDP.
    no_rank.delenv("LOCAL_RANK")
    no_rank.setattr(pretrain, "read_cached", lambda path, dm: None)  # no cache file yet
    with pytest.raises(RuntimeError, match="trained"):
        pretrain.obtain_predictor_from(cfg.predictor, cfg, dm)
    (run_cfg,) = trained
    assert run_cfg.trainer.strategy == "auto" and run_cfg.trainer.devices == 1


def test_rank_seed_gives_each_rank_its_own_draws() -> None:
    state = torch.get_rng_state()
    try:
        gen = torch.Generator()

        def draws(world: int, rank: int, epoch: int) -> torch.Tensor:
            trainer = SimpleNamespace(
                world_size=world,
                global_rank=rank,
                current_epoch=epoch,
                datamodule=SimpleNamespace(generator=gen),
            )
            torch.manual_seed(123)
            RankSeed(seed=0).on_train_epoch_start(trainer, None)
            return torch.rand(4)

        expected = torch.rand(4, generator=torch.Generator().manual_seed(rank_seed(0, 3, 1)))
        assert torch.equal(draws(2, 1, 3), expected)
        assert torch.rand(1, generator=gen).item() == pytest.approx(
            torch.rand(1, generator=torch.Generator().manual_seed(rank_seed(0, 3, 1))).item()
        )
        assert not torch.equal(draws(2, 0, 3), draws(2, 1, 3))
        assert torch.equal(draws(2, 1, 3), draws(2, 1, 3))  # a resumed epoch draws the same
        # One process: the run's random stream is left alone.
        assert torch.equal(
            draws(1, 0, 3), torch.rand(4, generator=torch.Generator().manual_seed(123))
        )
    finally:
        torch.set_rng_state(state)


# ---------------------------------------------------------------------------------- end to end
def run_entry(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    env = entry_env(cache)
    for key in RANK_VARIABLES:
        env.pop(key, None)
    proc = subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def steps_of(run_dir: Path) -> int:
    ckpt = torch.load(run_dir / "checkpoints" / "last.ckpt", weights_only=True)
    return int(ckpt["global_step"])


@pytest.mark.slow
def test_two_process_cpu_ddp_writes_once_and_matches_single_process(tmp_path) -> None:
    cache = tmp_path / "cache"
    recipe = ["experiment=tiny", "trainer.max_epochs=2", "data.samples_per_epoch=128"]
    ddp_dir, single_dir = tmp_path / "ddp", tmp_path / "single"
    # 2 ranks x 16 windows = the single run's global batch of 32; alpha from the same 32 windows.
    proc = run_entry(
        [
            "train.py",
            *recipe,
            *CPU_DDP,
            "data.batch_size=16",
            "optim.alpha_batches=2",
            f"hydra.run.dir={ddp_dir}",
        ],
        cache,
    )
    # Rank 0 alone wrote the model file and metrics.json (rank 1 logs beside them).
    assert sorted(tmp_path.rglob("metrics.json")) == [ddp_dir / "metrics.json"]
    assert sorted(tmp_path.rglob("prediflow.pt")) == [ddp_dir / "checkpoints" / "prediflow.pt"]
    rank1 = (ddp_dir / "train_ddp_process_1.log").read_text()
    assert "GLOBAL_RANK: 1, MEMBER: 2/2" in rank1
    # The cold cache's predictor (teacher, one-step teacher, student) was trained once, by rank 0;
    # the re-executed rank 1 read it from the cache. Both ranks log to the parent's stdout.
    for name in ("swiftdiff", "transfusion"):
        assert len(re.findall(f"no cached {name} predictor", proc.stdout)) == 1, name
    assert "no cached" not in rank1 and "reusing predictor" in rank1
    predictor = next((cache / "predictors").glob("swiftdiff-*.pt"))
    # The same global batches: as many optimiser steps as the single run (2 x 128 / 32).
    assert steps_of(ddp_dir) == 8
    run_entry(
        [
            "train.py",
            *recipe,
            "data.batch_size=32",
            "optim.alpha_batches=1",
            f"predictor.ckpt={predictor}",
            f"hydra.run.dir={single_dir}",
        ],
        cache,
    )
    assert steps_of(single_dir) == 8
    ddp = read_metrics(ddp_dir / "metrics.json")
    single = read_metrics(single_dir / "metrics.json")
    # One predictor and one evaluation protocol: its own baseline is identical.
    assert ddp["baselines"]["predictor"] == single["baselines"]["predictor"]
    for split in ("val", "test"):
        for key in KEYS:
            got, want = ddp[split][key], single[split][key]
            assert got == pytest.approx(want, rel=REL_TOL), (split, key, got, want)
    # Rank 0's evaluation is the standard one: a standalone evaluation of its file is identical.
    from prediflow.tasks.evaluate import run as evaluate

    threads = torch.get_num_threads()
    try:
        cfg = compose_cfg(
            "evaluate",
            [
                f"ckpt={ddp_dir / 'checkpoints' / 'prediflow.pt'}",
                f"paths.output_dir={tmp_path / 'eval'}",
                f"paths.cache_dir={cache}",
                "threads=1",
            ],
        )
        again, _ = evaluate(cfg)
    finally:
        torch.set_num_threads(threads)
    assert {k: again["test"][k] for k in KEYS} == {k: ddp["test"][k] for k in KEYS}


@pytest.mark.slow
def test_two_process_cpu_ddp_pretrain_trains_its_teacher_once(tmp_path) -> None:
    cache, run_dir = tmp_path / "cache", tmp_path / "run"
    proc = run_entry(
        ["pretrain.py", "experiment=tiny", *CPU_DDP, f"hydra.run.dir={run_dir}"], cache
    )
    assert sorted(tmp_path.rglob("metrics.json")) == [run_dir / "metrics.json"]
    assert (run_dir / "checkpoints" / "predictor.pt").is_file()
    # The distillation's teacher is a cached predictor: trained once, in one process by rank 0.
    assert len(re.findall("no cached transfusion predictor", proc.stdout)) == 1
    rank1 = (run_dir / "train_ddp_process_1.log").read_text()  # Lightning's name for rank 1
    assert "reusing predictor" in rank1 and "no cached" not in rank1
    metrics = read_metrics(run_dir / "metrics.json")
    assert metrics["config"]["refiner"] == "none" and metrics["test"]["ade_median"] > 0
