"""scripts/fingerprint.py: what it sees as a changed result and what it ignores."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fp():
    spec = importlib.util.spec_from_file_location("fingerprint", ROOT / "scripts/fingerprint.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write_run(run: Path, weight: float, lr: float, total_s: float, ade: float) -> None:
    """A run dir like train.py's: model file, metrics.json, csv/metrics.csv, a data .npz."""
    (run / "checkpoints").mkdir(parents=True)
    (run / "csv").mkdir()
    state = {"model": {"w": torch.full((2, 3), weight)}, "config": {"lr": lr, "dir": str(run)}}
    torch.save(state, run / "checkpoints/prediflow.pt")
    metrics = {"test": {"ade_median": ade}, "timing": {"total_s": total_s}, "wall_s": total_s}
    (run / "metrics.json").write_text(json.dumps(metrics))
    (run / "csv/metrics.csv").write_text(f"epoch,time,loss\n0,{total_s},0.5\n")
    np.savez(run / "trial.npz", human=np.arange(6.0).reshape(2, 3))


def _lines(fp, tree: Path, monkeypatch) -> dict[str, str]:
    monkeypatch.chdir(tree.parent)
    return dict(line.split(" ") for line in fp.fingerprint_tree(Path(tree.name)))


def test_equal_results_at_other_places_and_times_match(fp, tmp_path, monkeypatch) -> None:
    _write_run(tmp_path / "a/run", 1.0, 1e-3, total_s=0.1, ade=0.2)
    _write_run(tmp_path / "b/run", 1.0, 1e-3, total_s=9.9, ade=0.2)
    a = _lines(fp, tmp_path / "a/run", monkeypatch)
    b = _lines(fp, tmp_path / "b/run", monkeypatch)
    assert set(a) == {
        "run/checkpoints/prediflow.pt:tensors",
        "run/checkpoints/prediflow.pt:meta",
        "run/metrics.json",
        "run/csv/metrics.csv",
        "run/trial.npz",
    }
    assert a == b  # timing, wall time, clock columns and the tree's own path are ignored


@pytest.mark.parametrize(
    ("change", "differs"),
    [
        ({"weight": 1.0 + 1e-7}, {"run/checkpoints/prediflow.pt:tensors"}),
        ({"lr": 2e-3}, {"run/checkpoints/prediflow.pt:meta"}),
        ({"ade": 0.2000001}, {"run/metrics.json"}),
    ],
)
def test_a_changed_result_shows_where(fp, tmp_path, monkeypatch, change, differs) -> None:
    base = {"weight": 1.0, "lr": 1e-3, "total_s": 0.1, "ade": 0.2}
    _write_run(tmp_path / "a/run", **base)
    _write_run(tmp_path / "b/run", **{**base, **change})
    a = _lines(fp, tmp_path / "a/run", monkeypatch)
    b = _lines(fp, tmp_path / "b/run", monkeypatch)
    assert {k for k in a if a[k] != b[k]} == differs


def test_a_changed_array_or_loss_column_differs(fp, tmp_path, monkeypatch) -> None:
    _write_run(tmp_path / "a/run", 1.0, 1e-3, 0.1, 0.2)
    _write_run(tmp_path / "b/run", 1.0, 1e-3, 0.1, 0.2)
    np.savez(tmp_path / "b/run/trial.npz", human=np.arange(6.0).reshape(3, 2))  # same bytes
    (tmp_path / "b/run/csv/metrics.csv").write_text("epoch,time,loss\n0,0.1,0.49\n")
    a = _lines(fp, tmp_path / "a/run", monkeypatch)
    b = _lines(fp, tmp_path / "b/run", monkeypatch)
    assert {k for k in a if a[k] != b[k]} == {"run/trial.npz", "run/csv/metrics.csv"}


def test_an_empty_or_missing_tree_is_an_error(fp, tmp_path, capsys) -> None:
    (tmp_path / "empty").mkdir()
    assert fp.main([str(tmp_path / "empty")]) == 1
    assert fp.main([str(tmp_path / "missing")]) == 1
    err = capsys.readouterr().err
    assert "no result file" in err and "does not exist" in err
