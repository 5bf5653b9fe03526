"""Learning curves: the plateau verdict, reading Lightning CSV logs, metrics.json and the PNG."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from prediflow.lit.plateau import PlateauStop
from prediflow.metrics.convergence import plateau_step, plateau_verdict
from prediflow.report.curves import (
    find_metrics_csv,
    learning_curves,
    read_curve,
    read_curves,
    run_convergence,
    split_fits,
    stage_metric,
    verdict_line,
)
from prediflow.report.runs import group_runs, load_runs
from prediflow.report.schema import read_metrics
from tests.conftest import compose_cfg, tiny_overrides

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
STEPS = list(range(100, 4001, 100))  # 40 evaluations; the last quarter is (3000, 4000]


# ---------------------------------------------------------------- the verdict
def test_flattened_exponential_is_at_its_plateau_from_the_right_step() -> None:
    values = [0.2 + 0.1 * math.exp(-s / 300) for s in STEPS]
    v = plateau_verdict(STEPS, values, metric="val/ade_median")
    assert v["plateau"] and v["reason"] is None
    assert v["metric"] == "val/ade_median"
    assert v["window_steps"] == [3000.0, 4000] and v["last_step"] == 4000
    assert v["n_points"] == 40 and v["best_step"] == 4000
    assert v["best"] == pytest.approx(values[-1])
    assert 0 <= v["rel_change"] < 1e-4  # 0.1 (e^-10 - e^-13.3) / 0.2
    # Within 1 % of the best once 0.1 exp(-s/300) <= ~0.002, i.e. s >= 300 ln 50 = 1174.
    assert v["plateau_step"] == 1200


def test_steady_decline_is_not_at_its_plateau() -> None:
    values = [1.0 - 1e-4 * s for s in STEPS]
    v = plateau_verdict(STEPS, values)
    assert not v["plateau"] and v["reason"] is None
    assert v["rel_change"] == pytest.approx(0.1 / 0.7)  # best 0.7 by step 3000, 0.6 at 4000
    # A slow exponential that still gains 2 % in the last quarter is not flat either.
    slow = [0.2 + 0.1 * math.exp(-s / 4000) for s in STEPS]
    assert not plateau_verdict(STEPS, slow)["plateau"]


def test_noisy_flat_curve_is_at_its_plateau() -> None:
    rng = np.random.default_rng(0)
    values = list(0.3 + 0.003 * rng.standard_normal(len(STEPS)))  # 1 % noise, no trend
    v = plateau_verdict(STEPS, values)
    assert v["plateau"]
    # The range of the last quarter alone exceeds the tolerance: a range test would say "no".
    window = [x for s, x in zip(STEPS, values, strict=True) if s > 3000]
    assert (max(window) - min(window)) / window[-1] > 0.01


def test_rising_curve_counts_as_plateau() -> None:
    values = [0.3 - 0.1 * math.exp(-s / 300) + 2e-5 * s for s in STEPS]  # dips, then over-fits
    v = plateau_verdict(STEPS, values)
    assert v["plateau"] and v["rel_change"] < 0


def test_too_few_evaluations() -> None:
    v = plateau_verdict([2, 4, 6], [0.3, 0.2, 0.1])
    assert v["plateau"] is False and v["reason"] == "too few evaluations"
    assert v["n_points"] == 3 and v["rel_change"] is None
    v = plateau_verdict([], [])
    assert v["plateau"] is False and v["n_points"] == 0
    # NaNs do not count as evaluations.
    v = plateau_verdict([2, 4, 6, 8, 10], [0.3, float("nan"), 0.2, float("nan"), 0.2])
    assert v["reason"] == "too few evaluations" and v["n_points"] == 3 and v["n_nonfinite"] == 2


def test_nan_points_are_dropped() -> None:
    values = [0.2 + 0.1 * math.exp(-s / 300) for s in STEPS]
    holed = list(values)
    holed[5], holed[20] = float("nan"), float("inf")
    v = plateau_verdict(STEPS, holed)
    ref = plateau_verdict(
        [s for i, s in enumerate(STEPS) if i not in (5, 20)],
        [x for i, x in enumerate(values) if i not in (5, 20)],
    )
    assert v["n_nonfinite"] == 2 and v["n_points"] == 38
    assert {k: v[k] for k in ref if k != "n_nonfinite"} == {
        k: ref[k] for k in ref if k != "n_nonfinite"
    }
    assert json.loads(json.dumps(v)) == v  # finite numbers only: strict JSON


def test_unsorted_input_and_bad_arguments() -> None:
    values = [0.2 + 0.1 * math.exp(-s / 300) for s in STEPS]
    order = np.random.default_rng(1).permutation(len(STEPS))
    v = plateau_verdict([STEPS[i] for i in order], [values[i] for i in order])
    assert v == plateau_verdict(STEPS, values)
    assert plateau_verdict([10, 20, 30, 40], [1.0, 1.0, 1.0, 1.0])["plateau"]
    with pytest.raises(ValueError, match="steps"):
        plateau_verdict([1, 2], [1.0])
    with pytest.raises(ValueError, match="window_frac"):
        plateau_verdict(STEPS, values, window_frac=1.0)
    assert plateau_step([1, 2, 3], [0.5, 0.3, 0.301], tol=0.01) == 2


def test_evaluations_missing_on_one_side_of_the_window() -> None:
    v = plateau_verdict([1, 2, 3, 100], [0.4, 0.3, 0.2, 0.2])  # only the last lies in (75, 100]
    assert v["reason"] is None
    v = plateau_verdict([0, 0, 0, 0], [0.4, 0.3, 0.2, 0.2])
    assert not v["plateau"] and "inside" in v["reason"]


# ---------------------------------------------------------------- reading CSV logs
# What Lightning's CSVLogger writes for a refiner run: alpha, per-step train loss, then at each
# epoch's end the val metrics and the epoch's train loss (2 optimiser steps per epoch here).
REFINER_CSV = """\
alpha,epoch,step,train/loss_epoch,train/loss_step,val/ade,val/ade_median
10.1,,0,,,,
,0,0,,1.99,,
,0,1,,1.61,,
,0,1,,,0.27,0.30
,0,1,1.80,,,
,1,2,,1.38,,
,1,3,,1.77,,
,1,3,,,0.26,0.28
,1,3,1.58,,,
,2,4,,1.65,,
,2,5,,1.67,,
,2,5,,,0.25,nan
,2,5,1.66,,,
"""


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_read_curve_of_a_lightning_csv(tmp_path: Path) -> None:
    csv_path = write(tmp_path / "run" / "csv" / "metrics.csv", REFINER_CSV)
    assert find_metrics_csv(tmp_path / "run") == csv_path
    curve = read_curve(tmp_path / "run", "val/ade_median")
    assert curve.steps == [2, 4, 6]  # optimiser steps taken (Lightning's step index + 1)
    assert curve.values[:2] == [0.30, 0.28] and math.isnan(curve.values[2])
    assert curve.source == csv_path and curve.metric == "val/ade_median"
    assert read_curve(csv_path, "val/ade").values == [0.27, 0.26, 0.25]
    assert read_curve(csv_path, "train/loss_step").steps == [1, 2, 3, 4, 5, 6]


def test_missing_file_or_column_gives_none(tmp_path: Path) -> None:
    assert find_metrics_csv(tmp_path) is None
    assert read_curve(tmp_path, "val/ade_median") is None
    assert read_curve(tmp_path / "nope.csv", "val/ade_median") is None
    csv_path = write(tmp_path / "csv" / "metrics.csv", REFINER_CSV)
    assert read_curve(csv_path, "val/loss") is None
    write(tmp_path / "empty" / "csv" / "metrics.csv", "")
    assert read_curve(tmp_path / "empty", "val/loss") is None
    write(tmp_path / "bare" / "csv" / "metrics.csv", "epoch,step,val/loss\n0,1,\n")
    assert read_curve(tmp_path / "bare", "val/loss") is None
    v = run_convergence(tmp_path / "bare", "val/loss")
    assert v["plateau"] is False and "no val/loss" in v["reason"]


def test_stages_and_resumes_in_one_csv(tmp_path: Path) -> None:
    # Stage 1 (steps 0-5), stage 2 from step 0 again, killed after step 5, resumed from the
    # end-of-epoch checkpoint at step index 4: the resumed rows replace steps >= 4.
    rows = "epoch,step,val/loss\n"
    rows += "".join(f"{s // 2},{s},{10 - s if s % 2 else ''}\n" for s in range(6))
    rows += "".join(f"{s // 2},{s},{5 - 0.1 * s if s % 2 else ''}\n" for s in range(6))
    rows += "".join(f"{s // 2},{s},{4 - 0.1 * s if s % 2 else ''}\n" for s in range(4, 8))
    csv_path = write(tmp_path / "csv" / "metrics.csv", rows)
    first, second = read_curves(csv_path, "val/loss")
    assert first.steps == [2, 4, 6] and first.values == [9, 7, 5]
    assert second.steps == [2, 4, 6, 8]
    assert second.values == pytest.approx([4.9, 4.7, 3.5, 3.3])
    assert read_curve(csv_path, "val/loss") == second
    assert split_fits([(0, None), (1, 1.0), (1, 0.5)]) == [[(1, 0.5)]]  # last value per step


def test_stage_folders_without_a_run_logger(tmp_path: Path) -> None:
    import os

    old = write(tmp_path / "vae" / "csv" / "metrics.csv", "step,val/loss\n1,3.0\n")
    new = write(tmp_path / "dlow" / "csv" / "metrics.csv", "step,val/loss\n1,2.0\n")
    os.utime(old, (1, 1))
    assert find_metrics_csv(tmp_path) == new
    assert read_curve(tmp_path, "val/loss").values == [2.0]


def test_a_predictor_stage_is_judged_on_its_own_plateau_monitor(tmp_path: Path) -> None:
    header = "step,val/loss,val/ade_mean\n1,3,2\n"
    sampled = write(tmp_path / "new" / "csv" / "metrics.csv", header)
    write(tmp_path / "old" / "csv" / "metrics.csv", "step,val/loss\n1,3.0\n")
    student = {"train": {"plateau": {"monitor": "val/loss", "tol": 0.01}}}
    assert stage_metric(student, sampled.parents[1]) == "val/loss"
    # A plateau stop without a monitor watched PlateauStop's default, and is judged on it.
    unnamed = {"train": {"plateau": {"tol": 0.01}}}
    assert stage_metric(unnamed, sampled.parents[1]) == PlateauStop().monitor == "val/ade_median"
    # No plateau stop: the ADE of its val sample mean, or val/loss in a log without it.
    for pcfg in (None, {}, {"train": {"plateau": None}}):
        assert stage_metric(pcfg, tmp_path / "new") == "val/ade_mean"
        assert stage_metric(pcfg, tmp_path / "old") == "val/loss"


def test_verdict_lines() -> None:
    values = [0.2 + 0.1 * math.exp(-s / 300) for s in STEPS]
    line = verdict_line("A", plateau_verdict(STEPS, values, metric="val/ade_median"))
    assert line.startswith("A: plateau yes from step 1200 (best val/ade_median 0.2")
    line = verdict_line("B", plateau_verdict(STEPS, [1 - 1e-4 * s for s in STEPS]))
    assert line.startswith("B: plateau no, still improving") and "+14.29 %" in line
    assert "too few evaluations" in verdict_line("C", plateau_verdict([1], [1.0]))


def test_plot_of_synthetic_curves(tmp_path: Path) -> None:
    from prediflow.report.curves import Curve, CurveEntry, curve_verdict
    from prediflow.report.plots import plot_learning_curves

    def entry(label: str, values: list[float] | None, metric: str = "val/ade_median"):
        curve = None if values is None else Curve(metric, STEPS[: len(values)], values)
        return CurveEntry(label, tmp_path, curve, curve_verdict(curve, metric))

    entries = [
        entry("flat", [0.2 + 0.1 * math.exp(-s / 300) for s in STEPS]),
        entry("falling", [1 - 1e-4 * s for s in STEPS]),
        entry("short", [0.3, 0.2]),
        entry("none", None),
        entry("predictor", [1 + math.exp(-s / 500) for s in STEPS], "val/loss"),
    ]
    png = plot_learning_curves(entries, tmp_path / "lc.png")
    assert png.read_bytes()[:8] == PNG_MAGIC
    assert plot_learning_curves(entries[3:4], tmp_path / "no.png") is None
    assert not (tmp_path / "no.png").exists()


# ---------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Path:
    """A refiner run and a predictor run of 4 epochs each (2 optimiser steps per epoch)."""
    from prediflow.tasks.pretrain import run as pretrain
    from prediflow.tasks.train import run as train

    root = tmp_path_factory.mktemp("sweep")
    # TransFusion: cheaper to train in a cold cache than SwiftDiff's distillation chain; the
    # evaluation is not what is tested, so it is kept small.
    quick = ["predictor=transfusion", "data.max_eval_windows=4", "eval.timing_runs=1"]
    overrides = [*tiny_overrides(root / "0", cache_dir), "trainer.max_epochs=4", *quick]
    train(compose_cfg("train", overrides))
    overrides = [*tiny_overrides(root / "1", cache_dir), "recipe.transfusion.epochs=4", *quick]
    cfg = compose_cfg("pretrain", overrides)
    pretrain(cfg)
    return root


def test_runs_write_their_convergence(sweep: Path) -> None:
    refiner = read_metrics(sweep / "0" / "metrics.json")["convergence"]
    assert refiner["metric"] == "val/ade_median"
    assert refiner["n_points"] == 4 and refiner["last_step"] == 8
    assert refiner["window_steps"] == [6.0, 8] and isinstance(refiner["plateau"], bool)
    assert refiner["reason"] is None and refiner["rel_change"] is not None
    predictor = read_metrics(sweep / "1" / "metrics.json")["convergence"]
    assert predictor["metric"] == "val/loss"  # the predictor module logs no val ADE
    assert predictor["n_points"] == 4 and predictor["last_step"] == 8


def test_report_writes_learning_curves(
    sweep: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from prediflow.report.__main__ import main

    # A metrics.json written before the convergence block existed still gets its line.
    old = tmp_path / "old"
    old.mkdir()
    data = read_metrics(sweep / "0" / "metrics.json")
    stored = data.pop("convergence")
    data["config"]["seed"] = 1
    (old / "metrics.json").write_text(json.dumps(data))
    (old / "csv").mkdir()
    (old / "csv" / "metrics.csv").write_bytes((sweep / "0" / "csv" / "metrics.csv").read_bytes())
    entries = learning_curves(group_runs(load_runs(old)))
    assert len(entries) == 1 and entries[0].verdict == stored

    out = tmp_path / "report"
    with caplog.at_level(logging.INFO, logger="prediflow.report"):
        assert main([str(sweep), "--out", str(out), "--format", "md"]) == 0
    png = out / "learning_curves.png"
    assert png.stat().st_size > 0 and png.read_bytes()[:8] == PNG_MAGIC
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("convergence:")]
    assert len(lines) == 2
    assert any("seed 0: plateau" in line and "val/ade_median" in line for line in lines)
    assert any("val/loss" in line for line in lines)
