"""The fast suite's time budget (tests/conftest.py): which selection it applies to, the
budget's env var, and that an overrun fails the pytest session with the measured duration."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import (
    BUDGET_ENV,
    DEFAULT_BUDGET_S,
    budget_overrun,
    fast_suite_budget_s,
    is_fast_selection,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("markexpr", "fast"),
    [
        ("not slow and not gpu", True),
        ("not gpu and not slow", True),
        ("  not  slow and not gpu ", True),
        ("not gpu", False),
        ("slow", False),
        ("", False),
        (None, False),
        ("not slow and not gpu and not foo", False),
    ],
)
def test_budget_applies_to_the_fast_selection_only(markexpr, fast: bool) -> None:
    assert is_fast_selection(markexpr) is fast


def test_budget_comes_from_its_env_var() -> None:
    assert fast_suite_budget_s({}) == DEFAULT_BUDGET_S == 600.0
    assert fast_suite_budget_s({BUDGET_ENV: "42.5"}) == 42.5
    assert fast_suite_budget_s({BUDGET_ENV: ""}) == DEFAULT_BUDGET_S
    with pytest.raises(ValueError, match=BUDGET_ENV):
        fast_suite_budget_s({BUDGET_ENV: "ten minutes"})
    with pytest.raises(ValueError, match=">= 0"):
        fast_suite_budget_s({BUDGET_ENV: "-1"})


def test_overrun_message_names_the_measured_duration_and_the_budget() -> None:
    assert budget_overrun(599.9, 600.0) is None
    assert budget_overrun(600.0, 600.0) is None
    message = budget_overrun(612.34, 600.0)
    assert message is not None and "612.3 s" in message and "600 s" in message
    assert BUDGET_ENV in message


def _pytest(markexpr: str, budget: str) -> subprocess.CompletedProcess:
    env = {**os.environ, BUDGET_ENV: budget}
    node = "tests/test_budget.py::test_budget_comes_from_its_env_var"  # fast, no subprocess
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", markexpr, node],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_an_overrun_fails_the_fast_suite_session() -> None:
    over = _pytest("not slow and not gpu", "0")
    assert over.returncode == 1, over.stdout + over.stderr
    assert "fast-suite budget exceeded" in over.stdout and "over its budget of 0 s" in over.stdout
    assert "1 passed" in over.stdout  # the tests themselves passed
    # make test-all (-m "not gpu") has no budget: the same overrun passes.
    other = _pytest("not gpu", "0")
    assert other.returncode == 0 and "budget" not in other.stdout, other.stdout + other.stderr
