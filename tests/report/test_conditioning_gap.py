"""scripts/conditioning_gap.py: train loss and val error of two runs at shared steps."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("gap", ROOT / "scripts/conditioning_gap.py")
gap = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gap)


def write_log(run: Path, rows: list[tuple[int, float, float]]) -> Path:
    """A Lightning-style CSV: per epoch, one train-loss row and one val row at its last step."""
    (run / "csv").mkdir(parents=True)
    lines = ["epoch,step,train/loss_epoch,val/ade_median"]
    for epoch, (step, loss, val) in enumerate(rows):
        lines += [f"{epoch},{step},,{val}", f"{epoch},{step},{loss},"]
    (run / "csv" / "metrics.csv").write_text("\n".join(lines) + "\n")
    return run


def test_the_gap_pairs_the_runs_at_their_shared_val_steps(tmp_path, capsys) -> None:
    # "with" fits the training windows better and validates worse: overfitting through it.
    with_run = write_log(tmp_path / "with", [(9, 0.50, 1.30), (19, 0.30, 1.20), (29, 0.20, 1.15)])
    without = write_log(tmp_path / "without", [(9, 0.55, 1.28), (19, 0.36, 1.10)])
    assert gap.main([str(with_run), str(without), "--every", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line for line in out if line.strip()[:1].isdigit()]
    assert len(rows) == 2  # steps 10 and 20: the third val step is the with-run's alone
    assert "0.3000 / 0.3600 (0.833)" in rows[1] and "1.2000 / 1.1000 (1.091)" in rows[1]
    curve = gap.read_curve(with_run, gap.TRAIN)
    assert math.isnan(gap.value_at(curve, 0)) and gap.value_at(curve, 25) == 0.30


def test_a_run_without_a_log_is_a_clear_error(tmp_path, capsys) -> None:
    (tmp_path / "empty").mkdir()
    run = write_log(tmp_path / "with", [(9, 0.5, 1.3)])
    assert gap.main([str(run), str(tmp_path / "empty")]) == 2
    assert "no train/loss_epoch" in capsys.readouterr().err
