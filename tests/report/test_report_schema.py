"""The ``metrics.json`` format: one writer, one reader, a version (prediflow.report.schema)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from prediflow.report import MetricsFileError, load_runs
from prediflow.report.schema import (
    LEGACY_VERSION,
    SCHEMA_VERSION,
    TOP_LEVEL_KEYS,
    VERSION_KEY,
    file_version,
    read_metrics,
    write_metrics,
)

RESULTS = {
    "config": {"refiner": "flow", "robot_cond": True, "predictor": "swiftdiff", "seed": 0},
    "test": {"ade_best": 0.25, "fde_median": float("nan"), "group/wait/ade_median": 0.5},
    "val": {"ade_best": 0.3, "coverage_0.5s": float("inf")},
    "timing": {"total_s": 0.01, "device": "cpu"},
    "convergence": {"window_steps": (6.0, 8), "plateau": True, "reason": None},
    "wall_s": 1.5,
}


def test_round_trip_stamps_the_version_and_returns_what_was_written(tmp_path: Path) -> None:
    path = tmp_path / "run" / "metrics.json"
    before = json.dumps(RESULTS, sort_keys=True)
    assert write_metrics(path, RESULTS) == path
    assert json.dumps(RESULTS, sort_keys=True) == before  # the caller's dict is untouched
    raw = json.loads(path.read_text())
    assert raw[VERSION_KEY] == SCHEMA_VERSION
    back = read_metrics(path)
    assert VERSION_KEY not in back
    # Non-finite floats become null (strict JSON); tuples become lists; the rest is equal.
    assert back["test"] == {"ade_best": 0.25, "fde_median": None, "group/wait/ade_median": 0.5}
    assert back["val"]["coverage_0.5s"] is None
    assert back["convergence"]["window_steps"] == [6.0, 8]
    assert {k: back[k] for k in ("config", "timing", "wall_s")} == {
        k: RESULTS[k] for k in ("config", "timing", "wall_s")
    }
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()
    assert [p.name for p in path.parent.iterdir()] == ["metrics.json"]  # no temp file left


def test_a_second_write_replaces_the_file(tmp_path: Path) -> None:
    path = tmp_path / "metrics.json"
    write_metrics(path, {"config": {}, "test": {"ade_best": 1.0}})
    write_metrics(path, {"config": {}, "test": {"ade_best": 2.0}})
    assert read_metrics(path)["test"]["ade_best"] == 2.0


def test_writer_owns_the_version_key(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="schema_version"):
        write_metrics(tmp_path / "metrics.json", {VERSION_KEY: 1, "config": {}})
    with pytest.raises(TypeError, match="must be a dict"):
        write_metrics(tmp_path / "metrics.json", [1, 2])  # type: ignore[arg-type]
    assert not (tmp_path / "metrics.json").exists()


def test_legacy_file_without_a_version_reads_as_version_1(tmp_path: Path) -> None:
    body = {"config": {"refiner": "none", "predictor": "dlow"}, "test": {"ade_best": 0.4}}
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(body))
    assert LEGACY_VERSION == 1
    assert file_version(json.loads(path.read_text()), path) == 1
    assert read_metrics(path) == body
    # The report reads it like a new one.
    (run,) = load_runs(tmp_path)
    assert run.config["predictor"] == "dlow" and run.flat() == {"test/ade_best": 0.4}


def test_the_version_is_not_a_metric_of_the_report(tmp_path: Path) -> None:
    write_metrics(tmp_path / "metrics.json", {"config": {"refiner": "none"}, "test": {"ade": 1}})
    (run,) = load_runs(tmp_path)
    assert run.flat() == {"test/ade": 1.0} and VERSION_KEY not in run.metrics


@pytest.mark.parametrize("version", [SCHEMA_VERSION + 1, 99])
def test_newer_version_is_refused_naming_file_and_version(tmp_path: Path, version: int) -> None:
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps({VERSION_KEY: version, "config": {}, "test": {}}))
    with pytest.raises(MetricsFileError, match=f"{VERSION_KEY} {version} is newer") as err:
        read_metrics(path)
    assert str(path) in str(err.value)
    with pytest.raises(MetricsFileError, match="is newer"):
        load_runs(tmp_path)
    assert load_runs(tmp_path, skip_unfinished=True) == []


@pytest.mark.parametrize("version", ["1", 0, -1, 1.0, True, None, [1]])
def test_unknown_version_is_refused(tmp_path: Path, version: object) -> None:
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps({VERSION_KEY: version, "config": {}, "test": {}}))
    with pytest.raises(MetricsFileError, match="must be a positive integer") as err:
        read_metrics(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("not json", "cannot read"),
        ('{"config": {}, "test": ', "cannot read"),  # torn write
        ("[1, 2]", "expected a JSON object, got list"),
        ('"metrics"', "expected a JSON object, got str"),
        ("null", "expected a JSON object, got NoneType"),
    ],
)
def test_malformed_file_is_refused_naming_it(tmp_path: Path, text: str, problem: str) -> None:
    path = tmp_path / "metrics.json"
    path.write_text(text)
    with pytest.raises(MetricsFileError, match=problem) as err:
        read_metrics(path)
    assert str(path) in str(err.value)


def test_missing_file_is_refused_naming_it(tmp_path: Path) -> None:
    with pytest.raises(MetricsFileError, match="cannot read .*metrics.json"):
        read_metrics(tmp_path / "metrics.json")


def test_every_key_has_a_meaning() -> None:
    # The keys of real train / pretrain / evaluate files (the tasks' tests check them too).
    written = {"config", "val", "test", "baselines", "timing", "wall_s", "alpha", "convergence"}
    extra = {"convergence_stages", "data", "all", "ood", "fast_dev_run"}
    assert written | extra == set(TOP_LEVEL_KEYS)
    assert all(isinstance(v, str) and v for v in TOP_LEVEL_KEYS.values())
    assert VERSION_KEY not in TOP_LEVEL_KEYS and isinstance(SCHEMA_VERSION, int)
