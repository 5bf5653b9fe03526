"""The end-of-run results table, run names for W&B and the paper-recipe warning (issue #20)."""

from __future__ import annotations

from lightning.pytorch.loggers import WandbLogger

from prediflow.report.summary import format_summary, metric_rows, run_files, timing_line
from prediflow.tasks.common import build_loggers, paper_recipe_warning, run_label
from tests.conftest import compose_cfg


def block(ade: float, fde: float, apd: float = 0.0, **extra: float) -> dict[str, float]:
    """A metrics block with B/M/W = x, x + 0.01, x + 0.02."""
    out = {"apd": apd, **extra}
    for name, x in (("ade", ade), ("fde", fde)):
        out |= {f"{name}_best": x, f"{name}_median": x + 0.01, f"{name}_worst": x + 0.02}
    return out


METRICS = {
    "config": {"refiner": "flow", "robot_cond": True, "agg": "mean", "predictor": "swiftdiff"}
    | {"n": 50, "m": 10, "device": "cpu"},
    "test": block(0.188, 0.244, 1.293),
    "val": block(0.5, 0.6),
    "baselines": {
        "predictor": block(0.192, 0.270, 1.336, val=block(0.9, 0.9)),
        "sample_mean": block(0.189, 0.307),
        "last_frame": block(0.188, 0.306),
        "shrink": block(0.185, 0.300, 0.5, shrink_factor=0.3),
        "knn": block(0.105, 0.2, 2.75, k=50, stride=15),
    },
    "timing": {"predictor_s": 0.0052, "refiner_s": 0.0901, "total_s": 0.0971, "n": 50, "m": 10}
    | {"device": "Intel Xeon (cpu, 2 threads)"},
    "wall_s": 1513.0,
    "convergence": {"metric": "val/ade_median", "plateau": True, "plateau_step": 576},
}


def test_table_rows_model_first_then_the_baselines_present() -> None:
    rows = metric_rows(METRICS)
    assert [r[0] for r in rows] == [
        "SwiftDiff + PrediFlow",
        "SwiftDiff alone",
        "SwiftDiff sample mean",
        "SwiftDiff shrunk to mean (λ=0.3)",
        "held pose (last frame)",
        "kNN reference (K=50)",
    ]
    assert rows[0][1:] == ("0.188 / 0.198 / 0.208", "0.244 / 0.254 / 0.264", "1.293")
    val = metric_rows(METRICS, split="val")
    assert [r[0] for r in val] == ["SwiftDiff + PrediFlow", "SwiftDiff alone"]
    assert val[1][1] == "0.900 / 0.910 / 0.920"


def test_summary_text_has_results_timing_device_and_files() -> None:
    files = [("metrics", "out/metrics.json"), ("model file", "out/checkpoints/prediflow.pt")]
    text = format_summary(METRICS, files)
    lines = text.splitlines()
    assert lines[0] == "results on test (N=50, M=10): SwiftDiff + PrediFlow"
    assert lines[1].split("  ")[0] == "model"
    assert "SwiftDiff + PrediFlow" in lines[2] and "0.188 / 0.198 / 0.208" in lines[2]
    assert any(line.startswith("held pose (last frame)") for line in lines)
    timing = "inference 97.1 ms per observation (predictor 5.2 ms, refiner 90.1 ms, N=50, M=10)"
    assert any(line.startswith(timing) and "does not fit" in line for line in lines)
    assert "evaluated on cpu; wall time 25:13" in lines
    assert "convergence (val/ade_median): plateau from step 576" in lines
    assert lines[-3:] == [
        "files:",
        "  metrics     out/metrics.json",
        "  model file  out/checkpoints/prediflow.pt",
    ]
    assert len(lines) <= 20


def test_predictor_run_fast_dev_run_and_missing_values() -> None:
    pred = {"config": {"refiner": "none", "predictor": "transfusion", "n": 50, "m": 1}}
    pred |= {"test": block(0.2, 0.3, 2.6), "baselines": {"predictor": block(0.2, 0.3)}}
    assert [r[0] for r in metric_rows(pred)] == ["TransFusion"]  # no duplicate "alone" row
    assert format_summary(pred).startswith("results on test (N=50): TransFusion\n")
    fast = format_summary({"config": METRICS["config"], "fast_dev_run": True})
    assert fast.startswith("fast_dev_run of SwiftDiff + PrediFlow: trained one batch")
    sparse = {"config": {}, "test": {"ade_best": None, "ade_median": 0.2}}
    assert metric_rows(sparse)[0][1] == "- / 0.200 / -"
    assert timing_line({}) is None
    assert timing_line({"total_s": 0.01}) == (
        "inference 10.0 ms per observation; 60 Hz budget 16.7 ms: fits"
    )


def test_run_files_lists_what_exists(tmp_path) -> None:
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "predictor.pt").write_bytes(b"")
    (tmp_path / "metrics.json").write_text("{}")
    (tmp_path / "train.log").write_text("")
    assert run_files(tmp_path) == [
        ("metrics", str(tmp_path / "metrics.json")),
        ("model file", str(tmp_path / "checkpoints" / "predictor.pt")),
        ("log", str(tmp_path / "train.log")),
    ]


def test_run_label_and_the_wandb_run_is_named_after_the_overrides(tmp_path) -> None:
    assert run_label("train", "experiment=cpu,refiner=det") == "train experiment=cpu refiner=det"
    assert run_label("pretrain", "") == "pretrain" and run_label("train", None) == "train"
    cfg = compose_cfg(
        "train",
        ["experiment=tiny", "logger=default", "refiner=det", f"paths.output_dir={tmp_path}"],
    )
    assert cfg.logger.wandb.name is None
    wandb = [lg for lg in build_loggers(cfg) if isinstance(lg, WandbLogger)]
    assert len(wandb) == 1 and wandb[0]._experiment is None  # nothing started yet
    assert wandb[0]._name.startswith("train ") and "refiner=det" in wandb[0]._name


def test_paper_recipe_on_a_cpu_warns_with_the_step_count(tmp_path) -> None:
    cfg = compose_cfg("train", [f"paths.output_dir={tmp_path}"])
    message = paper_recipe_warning("paper", "cpu", cfg)
    assert message is not None
    assert "1000 epochs x 782 steps = 782,000 refiner steps" in message
    assert "needs a GPU" in message and "experiment=cpu" in message
    assert paper_recipe_warning("paper", "cuda", cfg) is None
    assert paper_recipe_warning("cpu", "cpu", cfg) is None


def test_a_cross_data_evaluation_shows_its_split_and_the_data_note() -> None:
    metrics = {
        "config": {"refiner": "none", "n": 5},
        "all": {"ade_best": 0.1, "ade_median": 0.2, "ade_worst": 0.3},
        "data": {"same_as_training": False, "note": "the data differ from the model's training"},
    }
    text = format_summary(metrics, [])
    assert "results on all" in text and "0.2" in text
    assert "the data differ from the model's training" in text
    same = dict(metrics, data={"same_as_training": True, "note": "same data"})
    assert "same data" not in format_summary(same, [])
