"""``python -m prediflow.data.describe`` prints a compact summary; JSON on request (issue #20)."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

from prediflow.data.describe import compact_items, parse_args, probe_lines, render

PROBE_ROW = {"ade_human": 0.2, "ade_robot": 0.18, "gain": 0.1, "n": 100}
STATS = {
    "name": "hrc_sim",
    "fps": 60.0,
    "t_obs": 30,
    "t_pred": 120,
    "n_joints": 24,
    "has_robot": True,
    "splits": {
        "train": {
            "trials": 24,
            "subjects": ["a", "b"],
            "frames": 1000,
            "hours": 0.5,
            "windows": 9,
        },
        "test": {
            "trials": 4,
            "subjects": ["c"],
            "frames": 200,
            "hours": 0.1,
            "windows": 3,
            "multimodal": {"share_unique_future": 0.25, "share_few_similar": 0.5},
            "event_windows": {"assist": 2, "avoid": 1},
        },
    },
    "validation": {"bone_std_max": 0.0026481, "n_handovers": 24, "ok": True},
    "probe": {
        "val": PROBE_ROW,
        "heldout": PROBE_ROW | {"per_event": {"avoid": PROBE_ROW, "wait": PROBE_ROW}},
    },
}


def test_render_is_compact_and_human_readable() -> None:
    out = io.StringIO()
    render(STATS, Console(file=out, width=100))
    text = out.getvalue()
    assert "dataset hrc_sim (60 Hz, J=24, T_o=30, T_p=120, robot=yes)" in text
    assert "test windows by event: assist 2, avoid 1" in text
    assert "simulator checks: bone_std_max 0.00265, n_handovers 24, ok yes" in text
    assert "heldout: ADE human-only 0.200 m, with robot 0.180 m, gain 10.0 % (100 windows)" in text
    assert "gain by event (heldout): avoid 10.0 % (100), wait 10.0 % (100)" in text
    assert "{" not in text and len(text.splitlines()) < 25  # no raw JSON


def test_helpers() -> None:
    assert compact_items({"a": 1.23456, "b": {"nested": 1}, "c": False}) == "a 1.23, c no"
    assert probe_lines({"val": PROBE_ROW})[0].startswith("  val: ADE human-only 0.200 m")


def test_flags(tmp_path) -> None:
    out = tmp_path / "s.json"
    assert parse_args(["data=hrc_sim", "--json"]) == (["data=hrc_sim"], True, False, None)
    assert parse_args(["--no-checks", "--json-out", str(out)]) == ([], False, True, out)
    assert parse_args([f"--json-out={out}"])[3] == out
    with pytest.raises(SystemExit, match="unknown option --jsn"):
        parse_args(["--jsn"])
    with pytest.raises(SystemExit, match="needs a file path"):
        parse_args(["--json-out"])
