"""The SLURM launcher presets (conf/hydra/launcher/) compose with the train and pretrain apps.

Each case asks the real entry point for its composed config (``--cfg all --resolve``, the way a
user checks a command before submitting it; Hydra refuses ``--cfg`` together with ``-m``), then
builds the submitit launcher from it. Nothing is submitted. Needs the ``slurm`` extra.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.helpers import entry_env

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None,
    reason="hydra-submitit-launcher is not installed (pip install -e '.[slurm]')",
)


def composed(script: str, *overrides: str) -> dict:
    """The resolved config ``script`` would run with these overrides."""
    env = entry_env()
    proc = subprocess.run(
        [sys.executable, script, *overrides, "--cfg", "all", "--resolve"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return yaml.safe_load(proc.stdout)


@pytest.mark.parametrize(
    ("launcher", "trainer", "gpus"),
    [("slurm", "gpu", 1), ("slurm_ddp", "ddp", 4)],
)
def test_slurm_presets_compose_and_build(launcher: str, trainer: str, gpus: int) -> None:
    from hydra.utils import instantiate

    cfg = composed("train.py", f"hydra/launcher={launcher}", f"trainer={trainer}")
    lcfg = cfg["hydra"]["launcher"]
    assert lcfg["_target_"].endswith("submitit_launcher.SlurmLauncher")
    assert lcfg["gpus_per_node"] == gpus and lcfg["nodes"] == 1
    # One task (DDP rank) per GPU: Lightning's SLURMEnvironment requires it.
    assert lcfg["tasks_per_node"] == gpus
    assert lcfg["timeout_min"] >= 60 and lcfg["cpus_per_task"] >= 1 and lcfg["mem_gb"] > 0
    if trainer == "ddp":
        # devices=-1: every GPU the job sees, i.e. gpus_per_node = tasks_per_node.
        assert cfg["trainer"]["strategy"] == "ddp" and cfg["trainer"]["devices"] == -1
    built = instantiate(lcfg)  # what Hydra does before submitting; submits nothing
    assert type(built).__name__ == "SlurmLauncher"
    assert built.params["tasks_per_node"] == gpus


def test_ddp_preset_follows_the_gpu_count() -> None:
    cfg = composed(
        "train.py",
        "hydra/launcher=slurm_ddp",
        "trainer=ddp",
        "hydra.launcher.gpus_per_node=8",
        "hydra.launcher.partition=gpu",
    )
    lcfg = cfg["hydra"]["launcher"]
    assert lcfg["gpus_per_node"] == lcfg["tasks_per_node"] == 8
    assert lcfg["partition"] == "gpu"


def test_pretrain_composes_with_the_ddp_preset() -> None:
    cfg = composed("pretrain.py", "hydra/launcher=slurm_ddp", "trainer=ddp", "experiment=tiny")
    assert cfg["hydra"]["launcher"]["tasks_per_node"] == 4
    assert cfg["trainer"]["strategy"] == "ddp"
