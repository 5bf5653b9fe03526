"""Report tables from hand-written metrics.json files (no training involved)."""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from prediflow.report import (
    MetricsFileError,
    Omitted,
    Table,
    build_tables,
    group_runs,
    load_runs,
    run_name,
    to_csv,
    to_latex,
    to_markdown,
)
from prediflow.report.tables import table_aggregation, table_improvement
from tests.helpers import CFG, bmw, write_run

# The paper's Table I numbers: SwiftDiff (predictor) and PrediFlow (flow + robot + mean).
SWIFTDIFF = (
    (0.163, 0.248, 0.506),
    (0.219, 0.406, 0.938),
    (0.228, 0.322, 0.574),
    (0.270, 0.464, 0.988),
)
PREDIFLOW = (
    (0.159, 0.221, 0.374),
    (0.232, 0.368, 0.664),
    (0.230, 0.299, 0.446),
    (0.288, 0.428, 0.717),
)
# Paper Table I, "Percentage of Improvement" row, rounded to 3 decimals as printed.
PAPER_IMPROVEMENT = (
    (2.454, 10.887, 26.087),
    (-5.936, 9.360, 29.211),
    (-0.877, 7.143, 22.300),
    (-6.667, 7.759, 27.429),
)


def sampler_baselines(shrink_ade: float, factor: float) -> dict:
    """A baselines block: the SwiftDiff predictor, its sample mean (ADE 0.3) and a shrunk mean."""
    return {
        "predictor": bmw(SWIFTDIFF),
        "sample_mean": bmw(((0.3,) * 3,) * 4),
        "shrink": bmw(((shrink_ade,) * 3,) * 4, shrink_factor=factor),
    }


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    """A multirun dir: PrediFlow (with baselines), agg=all, det, a predictor-only run, nested."""
    root = tmp_path / "multirun"
    write_run(
        root,
        "0",
        CFG,
        bmw(
            PREDIFLOW,
            apd=0.5,
            **{
                "fde_0.5s_best": 0.05,
                "fde_0.5s_median": 0.10,
                "fde_1s_median": 0.20,
                "ade_1.0s_best": 0.07,
                "group/handover/ade_median": 0.2,
                "group/handover/fde_median": 0.3,
                "group/idle/ade_median": 0.1,
            },
        ),
        baselines=sampler_baselines(shrink_ade=0.2, factor=0.5),
    )
    write_run(root, "1", {**CFG, "agg": "all"}, bmw(((0.150, 0.223, 0.416),) * 4, apd=0.9))
    write_run(root, "2", {**CFG, "refiner": "det"}, bmw(((0.168, 0.231, 0.392),) * 4))
    write_run(
        root,
        "3/nested/deeper",
        {**CFG, "refiner": "none", "predictor": "dlow"},
        bmw(((0.232, 0.730, 1.516),) * 4),
        timing={"predictor_s": 0.0752, "total_s": 0.0752, "device": "cpu"},
    )
    return root


@pytest.mark.parametrize(
    ("config", "name"),
    [
        ({"refiner": "flow", "robot_cond": True}, "SwiftDiff + PrediFlow"),
        ({"refiner": "flow", "robot_cond": False}, "SwiftDiff + Stoch. Refiner"),
        ({"refiner": "det", "robot_cond": True}, "SwiftDiff + Det. Interaction-aware Refiner"),
        ({"refiner": "det", "robot_cond": False}, "SwiftDiff + Det. Refiner"),
        ({"refiner": "gcn", "robot_cond": False}, "SwiftDiff + GCN Refiner"),
        ({"refiner": "gcn", "robot_cond": True}, "SwiftDiff + GCN Refiner (robot)"),
        ({"refiner": "none", "predictor": "humanmac"}, "HumanMAC"),
        ({"refiner": "flow", "robot_cond": True, "agg": "all"}, "SwiftDiff + PrediFlow (agg=all)"),
        ({"refiner": "none", "train_mode": "distill"}, "SwiftDiff"),
        ({"refiner": "none", "train_mode": "data"}, "SwiftDiff (trained on data)"),
        ({"refiner": "none", "predictor": "transfusion", "train_mode": "data"}, "TransFusion"),
    ],
)
def test_run_names(config: dict, name: str) -> None:
    assert run_name({"predictor": "swiftdiff", "agg": "mean", **config}) == name


def test_load_runs_recursive(sweep: Path) -> None:
    runs = load_runs(sweep)
    assert len(runs) == 4
    assert {r.path.relative_to(sweep).as_posix() for r in runs} == {
        "0",
        "1",
        "2",
        "3/nested/deeper",
    }


def test_improvement_matches_paper_table1(sweep: Path) -> None:
    table = table_improvement(group_runs(load_runs(sweep)))
    assert isinstance(table, Table)
    pred, ref, imp = table.rows
    assert pred.label == "SwiftDiff" and ref.label == "SwiftDiff + PrediFlow"
    assert imp.label == "Percentage of improvement"
    for cell, expected in zip(imp.cells, PAPER_IMPROVEMENT, strict=True):
        assert [round(v.mean, 3) for v in cell.values] == list(expected)
        assert cell.bold == tuple(e > 0 for e in expected)
    # ADE-B by hand: (0.163 - 0.159) / 0.163 * 100.
    assert imp.cells[0].values[0].mean == pytest.approx(0.004 / 0.163 * 100)
    md = to_markdown([table])
    assert "**2.454%** / **10.887%** / **26.087%**" in md
    assert "-5.936% / **9.360%** / **29.211%**" in md


def test_improvement_from_predictor_only_run(tmp_path: Path) -> None:
    """Without a baselines block, the predictor row comes from a refiner=none run."""
    write_run(tmp_path, "ref", CFG, bmw(((0.15, 0.3, 0.6),) * 4))
    write_run(tmp_path, "pred", {**CFG, "refiner": "none"}, bmw(((0.2, 0.4, 0.5),) * 4))
    table = table_improvement(group_runs(load_runs(tmp_path)))
    pct = [v.mean for v in table.rows[2].cells[0].values]
    # By hand: (0.2 - 0.15) / 0.2, (0.4 - 0.3) / 0.4, (0.5 - 0.6) / 0.5.
    assert pct == pytest.approx([25.0, 25.0, -20.0])


def test_seeds_aggregate_to_mean_std(tmp_path: Path) -> None:
    # Seed 1 also trained its own predictor (predictor_seed); seed 0 shares the cached one.
    for seed, ade, pseed in ((0, 0.1, None), (1, 0.3, 1)):
        write_run(
            tmp_path,
            f"s{seed}",
            {**CFG, "seed": seed, "predictor_seed": pseed},
            bmw(((ade, 0.4, 0.5),) * 4),
            baselines={"predictor": bmw(((0.4, 0.5, 0.6),) * 4)},
        )
    groups = group_runs(load_runs(tmp_path))
    assert len(groups) == 1 and sorted(groups[0].seeds) == [0, 1]
    s = groups[0].get("test/ade_best")
    assert (s.mean, s.n) == (pytest.approx(0.2), 2)
    assert s.std == pytest.approx(math.sqrt(0.02))  # sample std of {0.1, 0.3}
    assert groups[0].get("test/ade_median").std == 0.0
    md = to_markdown(build_tables(groups))
    assert "SwiftDiff + PrediFlow (2 seeds)" in md
    assert "0.200 ± 0.141" in md
    assert r"0.200$\pm$0.141" in to_latex(build_tables(groups))


def test_configs_differing_beyond_seed_get_unique_names(tmp_path: Path) -> None:
    write_run(tmp_path, "a", CFG, bmw(((0.1,) * 3,) * 4))
    write_run(tmp_path, "b", {**CFG, "n_steps": 4}, bmw(((0.1,) * 3,) * 4))
    names = sorted(g.name for g in group_runs(load_runs(tmp_path)))
    assert names == ["SwiftDiff + PrediFlow (n_steps=1)", "SwiftDiff + PrediFlow (n_steps=4)"]


def test_comparison_and_aggregation_tables(sweep: Path) -> None:
    items = {i.key: i for i in build_tables(group_runs(load_runs(sweep)))}
    comp = items["comparison"]
    labels = [r.label for r in comp.rows]
    # Predictor runs first, then predictor rows from baselines, honest baselines, PrediFlow last.
    assert labels == [
        "DLow",
        "SwiftDiff",
        "SwiftDiff sample mean",
        "SwiftDiff shrunk toward mean (factor 0.50)",
        "SwiftDiff + Det. Interaction-aware Refiner",
        "SwiftDiff + PrediFlow",
        "SwiftDiff + PrediFlow (agg=all)",
    ]
    assert comp.rows[0].cells[0].values[0].mean == pytest.approx(0.0752)
    assert comp.rows[1].cells[0].values[0].mean == pytest.approx(0.006)  # predictor_s
    assert comp.rows[2].cells[0].values == (None,)
    agg = items["aggregation"]
    assert [r.cells[0].text for r in agg.rows] == [
        "N/A",
        "Adding individual residuals (full stochasticity)",
        "Adding mean of residuals (robustness)",
    ]
    # ADE-B: agg=all (0.150) beats mean (0.159) and is bold; the predictor row is not compared.
    assert agg.rows[1].cells[1].bold[0] and not agg.rows[2].cells[1].bold[0]
    assert agg.columns[-1].header == "APD (whole-pose L2, m)"


@pytest.mark.parametrize("factor", [0.0, 1.0])
def test_shrink_row_is_dropped_when_it_repeats_another_row(tmp_path: Path, factor: float) -> None:
    """Shrinking by 0 is the sample mean and by 1 the predictor itself: no separate row."""
    write_run(
        tmp_path,
        "0",
        CFG,
        bmw(PREDIFLOW),
        baselines=sampler_baselines(shrink_ade=0.3, factor=factor),
    )
    comp = {i.key: i for i in build_tables(group_runs(load_runs(tmp_path)))}["comparison"]
    labels = [r.label for r in comp.rows]
    assert "SwiftDiff sample mean" in labels
    assert not any("shrunk" in label for label in labels)


@pytest.mark.parametrize(
    ("baseline", "label"),
    [("sample_mean", "SwiftDiff sample mean"), ("predictor", "SwiftDiff")],
    ids=["sample_mean_row", "predictor_row_without_its_own_run"],
)
def test_baseline_rows_come_from_the_group_with_the_most_seeds(
    tmp_path: Path, baseline: str, label: str
) -> None:
    """A one-seed run sorts first (flow without the robot), det has both seeds: their mean.

    Both rows taken from refiner runs' baselines: the sample mean, and the predictor's own row
    when it has no run of its own.
    """
    values = {0: 0.3, 1: 0.5}

    def baselines(seed: int) -> dict:
        return {baseline: bmw(((values[seed],) * 3,) * 4)}

    flow = {**CFG, "robot_cond": False, "seed": 1}
    write_run(tmp_path, "flow1", flow, bmw(PREDIFLOW), baselines=baselines(1))
    for seed in (0, 1):
        det = {**CFG, "refiner": "det", "seed": seed}
        write_run(tmp_path, f"det{seed}", det, bmw(PREDIFLOW), baselines=baselines(seed))
    comp = {i.key: i for i in build_tables(group_runs(load_runs(tmp_path)))}["comparison"]
    (row,) = [r for r in comp.rows if r.label == label]
    assert row.cells[1].values[1].mean == pytest.approx(0.4)


def test_v_prediction_rows_are_named_and_old_runs_count_as_eps(tmp_path: Path) -> None:
    pred = {**CFG, "refiner": "none", "predictor": "transfusion", "train_mode": "data"}
    old = {k: v for k, v in pred.items() if k != "train_mode"}  # written before either key
    write_run(tmp_path, "old", old, bmw(((0.2,) * 3,) * 4))
    write_run(tmp_path, "eps", {**pred, "prediction": "eps", "seed": 1}, bmw(((0.4,) * 3,) * 4))
    write_run(tmp_path, "v", {**pred, "prediction": "v"}, bmw(((0.1,) * 3,) * 4))
    groups = {g.name: g for g in group_runs(load_runs(tmp_path))}
    assert sorted(groups) == ["TransFusion", "TransFusion (v-prediction)"]
    # The old file and the eps run are one config (two seeds): mean of 0.2 and 0.4.
    assert groups["TransFusion"].get("test/ade_best").mean == pytest.approx(0.3)
    distilled = {**pred, "predictor": "swiftdiff", "train_mode": "distill", "prediction": "v"}
    assert run_name(distilled) == "SwiftDiff (v-teacher)"
    assert run_name({**pred, "predictor": "swiftdiff"}) == "SwiftDiff (trained on data)"


def test_events_and_horizon_tables(sweep: Path) -> None:
    items = {i.key: i for i in build_tables(group_runs(load_runs(sweep)))}
    ev = items["events"]
    assert [c.header for c in ev.columns] == [
        "handover ADE-M / ADE-W / FDE-M (whole-pose L2, m)",
        "idle ADE-M / ADE-W / FDE-M (whole-pose L2, m)",
    ]
    assert [r.label for r in ev.rows] == ["SwiftDiff + PrediFlow"]
    assert [v.mean if v else None for v in ev.rows[0].cells[1].values] == [0.1, None, None]
    hz = items["horizon"]
    assert [c.header for c in hz.columns] == [
        "ADE@1s B/M/W (whole-pose L2, m)",
        "FDE@0.5s B/M/W (whole-pose L2, m)",
        "FDE@1s B/M/W (whole-pose L2, m)",
    ]
    fde05 = hz.rows[0].cells[1].values
    assert [v.mean if v else None for v in fde05] == [0.05, 0.10, None]


def test_missing_tables_are_omitted(tmp_path: Path) -> None:
    write_run(tmp_path, "p", {**CFG, "refiner": "none"}, bmw(((0.2, 0.3, 0.4),) * 4))
    items = build_tables(group_runs(load_runs(tmp_path)))
    omitted = {i.key for i in items if isinstance(i, Omitted)}
    assert omitted == {
        "improvement",
        "aggregation",
        "events",
        "extras",
        "horizon",
        "calibration",
        "training",
    }
    md = to_markdown(items)
    assert (
        "Table I: percentage of improvement with the refiner: omitted (no run with refiner=flow"
        in md
    )
    assert "% Table III" in to_latex(items)
    assert "### Table II" in md
    # A refiner run with no predictor numbers anywhere: Table I omitted, not a crash.
    write_run(tmp_path, "r", {**CFG, "predictor": "dlow"}, bmw(((0.2,) * 3,) * 4))
    t1 = table_improvement(group_runs(load_runs(tmp_path)))
    assert isinstance(t1, Omitted) and "no predictor numbers" in t1.reason
    assert isinstance(table_aggregation([]), Omitted)
    assert all(isinstance(i, Omitted) for i in build_tables([]))


def test_renderers(sweep: Path) -> None:
    items = build_tables(group_runs(load_runs(sweep)))
    tex = to_latex(items)
    assert tex.count(r"\begin{table*}") == 6 and r"\toprule" in tex and r"\bottomrule" in tex
    assert "Model & ADE-B/M/W (whole-pose L2, m) & FDE-B/M/W (whole-pose L2, m)" in tex
    assert r"\textbf{2.454\%} / \textbf{10.887\%} / \textbf{26.087\%}" in tex
    assert "0.163 / 0.248 / 0.506" in tex
    rows = list(csv.DictReader(io.StringIO(to_csv(items))))
    hit = [
        r
        for r in rows
        if r["table"] == "improvement"
        and r["model"] == "SwiftDiff"
        and r["column"] == "ADE-B/M/W (whole-pose L2, m)"
        and r["part"] == "best"
    ]
    assert len(hit) == 1 and float(hit[0]["mean"]) == 0.163 and hit[0]["n_seeds"] == "1"


def test_corrupt_metrics_file(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    write_run(tmp_path, "good", CFG, bmw(((0.1,) * 3,) * 4))
    bad = tmp_path / "bad" / "metrics.json"
    bad.parent.mkdir()
    bad.write_text('{"test": {"ade_best": 0.1')  # truncated mid-write
    partial = tmp_path / "partial" / "metrics.json"
    partial.parent.mkdir()
    partial.write_text(json.dumps({"val": {}}))
    with pytest.raises(MetricsFileError, match=str(bad)):
        load_runs(tmp_path)
    with pytest.raises(MetricsFileError, match=r"missing section\(s\) \['test', 'config'\]"):
        load_runs(partial)
    with caplog.at_level(logging.WARNING, logger="prediflow.report.runs"):
        runs = load_runs(tmp_path, skip_unfinished=True)
    assert [r.path.name for r in runs] == ["good"]
    assert str(bad) in caplog.text and str(partial) in caplog.text
    with pytest.raises(FileNotFoundError):
        load_runs(tmp_path / "nope")


def test_cli_subprocess(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "prediflow.report", str(sweep), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Percentage of improvement" in proc.stdout
    for name in ("tables.md", "tables.tex", "tables.csv", "horizon.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "tables.md").read_text() == proc.stdout
    assert (out / "horizon.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A corrupt file: exit status 2 and the file named on stderr, no traceback.
    (sweep / "x").mkdir()
    (sweep / "x" / "metrics.json").write_text("not json")
    proc = subprocess.run(
        [sys.executable, "-m", "prediflow.report", str(sweep), "--format", "md", "--no-plot"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert str(sweep / "x" / "metrics.json") in proc.stderr and "Traceback" not in proc.stderr


def test_readme_block_is_replaced(sweep: Path, tmp_path: Path) -> None:
    from prediflow.report.__main__ import BEGIN, END, main, replace_block

    readme = tmp_path / "README.md"
    readme.write_text(f"# Title\n\nintro\n{BEGIN}\nold table\n{END}\n\n## Next\n")
    assert (
        main([str(sweep), "--out", str(tmp_path / "r"), "--no-plot", "--readme", str(readme)]) == 0
    )
    text = readme.read_text()
    assert "old table" not in text and text.startswith("# Title\n\nintro\n")
    assert text.endswith(f"{END}\n\n## Next\n")
    block = text.split(BEGIN)[1].split(END)[0]
    assert "Percentage of improvement" in block
    assert f"python -m prediflow.report {sweep}" in block
    assert block.strip().endswith((tmp_path / "r" / "tables.md").read_text().strip())
    # Running it again replaces the block instead of appending a second one.
    assert (
        main([str(sweep), "--out", str(tmp_path / "r"), "--no-plot", "--readme", str(readme)]) == 0
    )
    assert readme.read_text() == text
    with pytest.raises(ValueError, match="block"):
        replace_block("no markers", "x")
    readme.write_text("no markers here")
    assert main([str(sweep), "--no-plot", "--readme", str(readme)]) == 2


def test_wide_and_narrow_predictors_are_two_rows(tmp_path: Path) -> None:
    # size=cpu_wide beside size=cpu: same refiner config and seed, other predictor widths.
    for name, width in (("narrow", 128), ("wide", 384)):
        cfg = {**CFG, "predictor_latent": width, "teacher_latent": width}
        write_run(tmp_path, name, cfg, bmw(((width / 1000,) * 3,) * 4))
    groups = {g.name: g for g in group_runs(load_runs(tmp_path))}
    assert sorted(groups) == [
        "SwiftDiff + PrediFlow (predictor_latent=128, teacher_latent=128)",
        "SwiftDiff + PrediFlow (predictor_latent=384, teacher_latent=384)",
    ]
    wide = groups["SwiftDiff + PrediFlow (predictor_latent=384, teacher_latent=384)"]
    assert wide.get("test/ade_best").mean == pytest.approx(0.384)


def test_older_runs_join_the_one_group_that_records_what_they_lack(tmp_path: Path) -> None:
    # Seed 0 written before train_mode and the widths were recorded, seed 1 after: one row of 2
    # seeds, named from the complete config.
    later = {"train_mode": "distill", "prediction": "x0", "predictor_latent": 128}
    write_run(tmp_path, "s0", {**CFG, "seed": 0}, bmw(((0.1, 0.2, 0.3),) * 4))
    write_run(tmp_path, "s1", {**CFG, "seed": 1, **later}, bmw(((0.3, 0.2, 0.3),) * 4))
    groups = group_runs(load_runs(tmp_path))
    assert len(groups) == 1 and sorted(groups[0].seeds) == [0, 1]
    assert groups[0].config["predictor_latent"] == 128
    assert groups[0].get("test/ade_best").mean == pytest.approx(0.2)
    # With a wide run beside it, the old run could be either: it stays its own row.
    write_run(
        tmp_path,
        "w1",
        {**CFG, "seed": 1, **later, "predictor_latent": 384},
        bmw(((0.5,) * 3,) * 4),
    )
    groups = group_runs(load_runs(tmp_path))
    assert sorted(len(g.runs) for g in groups) == [1, 1, 1]
    # A run that disagrees on a later key it does record never joins.
    for d in ("s0", "w1"):
        shutil.rmtree(tmp_path / d)
    write_run(tmp_path, "v0", {**CFG, "seed": 0, "prediction": "v"}, bmw(((0.1,) * 3,) * 4))
    assert len(group_runs(load_runs(tmp_path))) == 2


def test_row_names_do_not_list_keys_an_older_run_lacks() -> None:
    from prediflow.report.runs import RunGroup, _disambiguate

    later = {"train_mode": "distill", "prediction": "x0", "predictor_latent": 128}
    groups = [
        RunGroup("PrediFlow (agg=all)", {**CFG, "agg": "all", **later}, []),
        RunGroup("PrediFlow (agg=all)", {**CFG, "agg": "all", "n_steps": 8}, []),
    ]
    _disambiguate(groups)
    assert [g.name for g in groups] == [
        "PrediFlow (agg=all) (n_steps=1)",
        "PrediFlow (agg=all) (n_steps=8)",
    ]


def test_table_iii_pairs_an_older_agg_all_run_with_a_group_that_records_more(
    tmp_path: Path,
) -> None:
    # The agg=mean row merges seed 0 (older) with seed 1 (records train_mode and prediction);
    # the agg=all re-evaluation of seed 0 is older too, and still its Table III partner.
    later = {"train_mode": "distill", "prediction": "x0"}
    write_run(tmp_path, "s0", {**CFG, "seed": 0}, bmw(((0.15, 0.2, 0.3),) * 4))
    write_run(tmp_path, "s1", {**CFG, "seed": 1, **later}, bmw(((0.17, 0.2, 0.3),) * 4))
    write_run(tmp_path, "all", {**CFG, "agg": "all"}, bmw(((0.12, 0.2, 0.4),) * 4))
    items = {i.key: i for i in build_tables(group_runs(load_runs(tmp_path)))}
    agg = items["aggregation"]
    assert [r.label for r in agg.rows] == [
        "SwiftDiff + PrediFlow (agg=all)",
        "SwiftDiff + PrediFlow",
    ]
    mean_row = agg.rows[1].cells[1].values[0]
    assert (mean_row.mean, mean_row.n) == (pytest.approx(0.16), 2)  # both seeds
    # a key both record and disagree on still tells runs apart
    from prediflow.report.runs import configs_match

    assert configs_match({**CFG, **later}, CFG) and not configs_match(
        {**CFG, "prediction": "v"}, {**CFG, "prediction": "x0"}
    )
    assert configs_match(CFG, {**CFG, "agg": "all"}, ignore=("agg",))
    assert not configs_match(CFG, {**CFG, "n_steps": 8}, ignore=("agg",))


def test_reevaluations_do_not_split_or_double_groups(tmp_path: Path) -> None:
    from prediflow.report.runs import group_runs, load_runs

    base = {"refiner": "none", "predictor": "swiftdiff", "robot_cond": False, "agg": "mean"}
    body = {"test": {"ade_best": 0.2, "ade_median": 0.3, "ade_worst": 0.4}}
    for name, extra in [("a", {"seed": 0, "n_steps": None}), ("b", {"seed": 0, "ckpt": "x.pt"})]:
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(
            json.dumps({**body, "config": {**base, **extra}})
        )
    groups = group_runs(load_runs(tmp_path))
    assert len(groups) == 1 and groups[0].name == "SwiftDiff"
    assert groups[0].get("test/ade_median").n == 1  # one result, not two seeds


def test_predictor_runs_without_train_mode_get_the_default_route(tmp_path: Path) -> None:
    # Older metrics.json files (train.py's refiner=none runs before stop 22 too) do not record
    # train_mode; a distilled SwiftDiff must still merge with the pretrain evaluation that does.
    for name, extra in (("old", {}), ("new", {"train_mode": "distill"})):
        d = tmp_path / name
        d.mkdir()
        cfg = {"predictor": "swiftdiff", "refiner": "none", "seed": 0, **extra}
        (d / "metrics.json").write_text(json.dumps({"test": {"ade_best": 0.1}, "config": cfg}))
    runs = load_runs(tmp_path)
    assert {r.config["train_mode"] for r in runs} == {"distill"}
    assert [g.name for g in group_runs(runs)] == ["SwiftDiff"]


def test_knn_reference_rows(tmp_path: Path) -> None:
    """The kNN reference rows sit with the baselines, once per K, and are never bold."""
    knn = bmw(((0.10, 0.19, 0.53),) * 4, k=50, stride=15)
    knn_mean = bmw(((0.156,) * 3,) * 4, k=50)
    write_run(
        tmp_path,
        "0",
        CFG,
        bmw(PREDIFLOW),
        baselines={
            "predictor": bmw(SWIFTDIFF),
            "last_frame": bmw(((0.178,) * 3,) * 4),
            "sample_mean": bmw(((0.3,) * 3,) * 4),
            "knn": {**knn, "val": knn},
            "knn_mean": {**knn_mean, "val": knn_mean},
        },
    )
    # The same K from a predictor-only run: no second pair of rows; another K: a second pair.
    pred = {**CFG, "refiner": "none"}
    write_run(tmp_path, "1", pred, bmw(SWIFTDIFF), baselines={"knn": knn, "knn_mean": knn_mean})
    other_k = bmw(((0.12, 0.2, 0.4),) * 4, k=10, stride=15)
    write_run(tmp_path, "2", {**pred, "n": 10}, bmw(SWIFTDIFF), baselines={"knn": other_k})
    comp = {i.key: i for i in build_tables(group_runs(load_runs(tmp_path)))}["comparison"]
    labels = [r.label for r in comp.rows]
    assert labels[labels.index("Constant pose (last observed frame held)") + 1 :][:4] == [
        "kNN reference (K=50 nearest training futures)",
        "kNN reference mean (of the K=50 futures)",
        "kNN reference (K=10 nearest training futures)",
        "SwiftDiff sample mean",
    ]
    row = comp.rows[labels.index("kNN reference (K=50 nearest training futures)")]
    assert [v.mean for v in row.cells[1].values] == [0.10, 0.19, 0.53]
    assert row.cells[0].values == (None,)  # no inference time
    # Lowest ADE-B is the reference's 0.10, but the bold goes to the best model (0.159).
    assert not any(row.cells[1].bold) and not row.compare
    best = comp.rows[labels.index("SwiftDiff + PrediFlow")]
    assert best.cells[1].bold[0]
    assert "kNN reference:" in comp.note and "Baseline rows" in comp.note
    md = to_markdown([comp])
    assert "| kNN reference mean (of the K=50 futures) | – | 0.156 / 0.156 / 0.156 |" in md
    assert "kNN reference (K=50 nearest training futures)" in to_latex([comp])
    # The val split has no baseline rows (the baselines' val numbers stay nested).
    val = {i.key: i for i in build_tables(group_runs(load_runs(tmp_path)), split="val")}
    assert not any("kNN" in r.label for r in val["comparison"].rows)


def test_old_runs_without_knn_have_no_knn_rows(sweep: Path) -> None:
    comp = {i.key: i for i in build_tables(group_runs(load_runs(sweep)))}["comparison"]
    assert not any("kNN" in r.label for r in comp.rows)
    assert "kNN" not in comp.note


def test_training_table_shows_cost_and_convergence(tmp_path: Path) -> None:
    import json

    from prediflow.report.breakdowns import table_training

    for seed, wall, last in ((0, 600.0, 1600), (1, 1200.0, 2000)):
        run = write_run(tmp_path, f"s{seed}", {**CFG, "seed": seed}, bmw(((0.1, 0.2, 0.3),) * 4))
        metrics = json.loads((run / "metrics.json").read_text())
        metrics |= {
            "wall_s": wall,
            "convergence": {"last_step": last, "best_step": last - 100, "rel_change": 0.004},
            "convergence_stages": {"teacher": {"last_step": 960, "best_step": 576}},
        }
        (run / "metrics.json").write_text(json.dumps(metrics))
    table = table_training(group_runs(load_runs(tmp_path)))
    md = to_markdown([table])
    # By hand: wall (10 + 20) / 2 = 15 min, std sqrt(50) = 7.07; steps mean 1800 / 1700.
    row = "| 15.0 ± 7.1 | 1800 ± 283 / 1700 ± 283 | 0.40 ± 0.00 | 960 ± 0 / 576 ± 0 | – / – |"
    assert row in md
    assert table_training([]).reason == "no run reports wall_s"
