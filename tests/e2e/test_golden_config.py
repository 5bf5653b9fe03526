"""Golden ``--cfg job`` files: every experiment's resolved train and pretrain config, pinned.

A change to any resolved value of ``python train.py experiment=X --cfg job --resolve`` (or
``pretrain.py``) fails here with a diff. When the change is meant, regenerate the files and
review the diff in git:

    PREDIFLOW_UPDATE_GOLDEN=1 .venv/bin/python -m pytest -q tests/e2e/test_golden_config.py
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from tests.conftest import CONF, compose_cfg

GOLDEN = Path(__file__).resolve().parent / "golden"
EXPERIMENTS = ("tiny", "cpu", "paper", "realtime_cpu", "handover_cpu")
UPDATE_ENV = "PREDIFLOW_UPDATE_GOLDEN"


def job_yaml(task: str, experiment: str) -> str:
    """The YAML that ``python <task>.py experiment=<experiment> --cfg job --resolve`` prints."""
    cfg = OmegaConf.to_container(compose_cfg(task, [f"experiment={experiment}"]))
    cfg.pop("hydra")  # --cfg job leaves the hydra node out
    return OmegaConf.to_yaml(OmegaConf.create(cfg), resolve=True)


def golden_diff(want: str, got: str, name: str) -> str:
    """A unified diff from the golden file's text to the composed one ('' when equal)."""
    lines = difflib.unified_diff(
        want.splitlines(keepends=True),
        got.splitlines(keepends=True),
        fromfile=f"tests/e2e/golden/{name} (golden)",
        tofile=f"{name} (composed now)",
    )
    return "".join(lines)


def test_every_experiment_has_a_golden_case() -> None:
    on_disk = {p.stem for p in (CONF / "experiment").glob("*.yaml")}
    assert on_disk == set(EXPERIMENTS), "add the new experiment to EXPERIMENTS (and its goldens)"


@pytest.mark.parametrize("experiment", EXPERIMENTS)
@pytest.mark.parametrize("task", ["train", "pretrain"])
def test_resolved_job_config_matches_its_golden_file(
    task: str, experiment: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("PREDIFLOW_CACHE", raising=False)  # paths.cache_dir reads it
    monkeypatch.delenv("PREDIFLOW_HANDOVER", raising=False)  # data=handover's source.root
    name = f"{task}-{experiment}.yaml"
    path = GOLDEN / name
    got = job_yaml(task, experiment)
    if os.environ.get(UPDATE_ENV) == "1":
        path.write_text(got)
    if not path.exists():
        pytest.fail(f"no golden file {path}; create it with {UPDATE_ENV}=1 (see module docstring)")
    diff = golden_diff(path.read_text(), got, name)
    if diff:
        pytest.fail(
            f"{task}.py experiment={experiment} resolves differently from "
            f"tests/e2e/golden/{name}.\n"
            f"If the change is meant, regenerate with {UPDATE_ENV}=1 (module docstring).\n{diff}",
            pytrace=False,
        )


def test_golden_diff_is_readable() -> None:
    diff = golden_diff("a: 1\nb: 2\n", "a: 1\nb: 3\n", "x.yaml")
    assert "-b: 2" in diff and "+b: 3" in diff and "tests/e2e/golden/x.yaml" in diff
    assert golden_diff("a: 1\n", "a: 1\n", "x.yaml") == ""
