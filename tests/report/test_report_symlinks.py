"""The report follows symlinked run folders (#16 item 5), once per real run, without looping."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from prediflow.report import group_runs, load_runs
from prediflow.report.runs import find_metrics_files

pytestmark = pytest.mark.skipif(
    not hasattr(os, "symlink") or sys.platform == "win32", reason="needs POSIX symlinks"
)


def write_run(d: Path, refiner: str, ade: float, seed: int = 0) -> Path:
    d.mkdir(parents=True)
    config = {"refiner": refiner, "robot_cond": True, "agg": "mean", "predictor": "swiftdiff"}
    body = {"ade_best": ade, "ade_median": ade + 0.1, "ade_worst": ade + 0.2}
    (d / "metrics.json").write_text(json.dumps({"test": body, "config": {**config, "seed": seed}}))
    return d


@pytest.fixture
def linked(tmp_path: Path) -> Path:
    """``compare/`` holds only links: to two runs elsewhere and to a whole sweep folder."""
    store = tmp_path / "store"
    write_run(store / "flow_run", "flow", 0.1)
    write_run(store / "sweep" / "0", "det", 0.2)
    write_run(store / "sweep" / "1", "gcn", 0.3)
    compare = tmp_path / "compare"
    compare.mkdir()
    (compare / "a_flow").symlink_to(store / "flow_run", target_is_directory=True)
    (compare / "b_sweep").symlink_to(store / "sweep", target_is_directory=True)
    return compare


def test_symlinked_run_folders_are_found(linked: Path) -> None:
    runs = load_runs(linked)
    # Paths stay as reached through the links (not resolved to store/).
    assert [r.path.relative_to(linked).as_posix() for r in runs] == [
        "a_flow",
        "b_sweep/0",
        "b_sweep/1",
    ]
    assert sorted(r.config["refiner"] for r in runs) == ["det", "flow", "gcn"]
    assert len(group_runs(runs)) == 3


def test_a_run_reached_twice_counts_once_and_cycles_end(linked: Path, tmp_path: Path) -> None:
    # The same run directly and through a link, a linked metrics.json file, and a loop.
    write_run(linked / "c_real", "meanflow", 0.4)
    (linked / "d_again").symlink_to(linked / "c_real", target_is_directory=True)
    (linked / "e_file").mkdir()
    (linked / "e_file" / "metrics.json").symlink_to(linked / "c_real" / "metrics.json")
    (linked / "b_sweep" / "0" / "loop").symlink_to(linked, target_is_directory=True)
    files = find_metrics_files(linked)
    assert [f.relative_to(linked).as_posix() for f in files] == [
        "a_flow/metrics.json",
        "b_sweep/0/metrics.json",
        "b_sweep/1/metrics.json",
        "c_real/metrics.json",
    ]
    # A broken link is not a run folder and does not stop the walk.
    (linked / "f_broken").symlink_to(tmp_path / "nowhere", target_is_directory=True)
    assert len(load_runs(linked)) == 4


def test_a_symlinked_root_and_the_cli(linked: Path, tmp_path: Path) -> None:
    root = tmp_path / "latest"
    root.symlink_to(linked, target_is_directory=True)
    assert len(load_runs(root)) == 3
    out = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "prediflow.report", str(root), "--out", str(out), "--no-plot"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "3 runs in 3 configurations" in proc.stderr
    assert "SwiftDiff + GCN Refiner (robot)" in proc.stdout
