"""The CSV learning curve survives a resumed run (Lightning's writer deletes metrics.csv)."""

from __future__ import annotations

import csv
from pathlib import Path

from prediflow.lit.csv_logger import ResumableCSVLogger


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_earlier_rows_and_columns_are_kept(tmp_path: Path) -> None:
    first = ResumableCSVLogger(str(tmp_path), name="csv", version="")
    first.log_metrics({"train/loss": 1.0, "epoch": 0}, step=0)
    first.log_metrics({"val/ade": 0.5, "epoch": 0}, step=1)
    first.save()
    path = tmp_path / "csv" / "metrics.csv"
    assert len(rows(path)) == 2
    # The resumed attempt logs a new column and none of the old val column yet.
    second = ResumableCSVLogger(str(tmp_path), name="csv", version="")
    second.log_metrics({"train/loss": 0.8, "train/lr": 1e-3, "epoch": 1}, step=2)
    second.save()
    got = rows(path)
    assert [r["step"] for r in got] == ["0", "1", "2"]
    assert got[1]["val/ade"] == "0.5" and got[2]["train/lr"] == "0.001"
    assert set(got[0]) == {"epoch", "step", "train/loss", "train/lr", "val/ade"}


def test_a_fresh_run_starts_an_empty_file(tmp_path: Path) -> None:
    log = ResumableCSVLogger(str(tmp_path), name="csv", version="")
    log.log_metrics({"x": 2.0}, step=0)
    log.save()
    assert rows(tmp_path / "csv" / "metrics.csv") == [{"x": "2.0", "step": "0"}]
