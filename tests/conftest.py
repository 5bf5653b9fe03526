"""Shared fixtures: the tiny run configuration (experiment=tiny), composed in-process."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

CONF = Path(__file__).resolve().parents[1] / "conf"
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def tiny_overrides(tmp: Path, cache: Path) -> list[str]:
    """The overrides every in-process run test uses: tiny data, models and one epoch."""
    return ["experiment=tiny", f"paths.cache_dir={cache}", f"paths.output_dir={tmp}"]


def compose_cfg(config_name: str, overrides: list[str]) -> DictConfig:
    """Compose a root config outside a Hydra app and register it as the current Hydra config."""
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name, overrides=overrides, return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    return cfg


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One data/predictor cache for the whole session (the tiny study is generated once)."""
    return tmp_path_factory.mktemp("cache")


# ------------------------------------------------------------------------ fast-suite budget
#: The selection of ``make test`` (the fast suite); the budget applies to it only.
FAST_SELECTION = "not slow and not gpu"
#: Seconds the fast suite may take (env var, default 600).
BUDGET_ENV = "PREDIFLOW_FAST_SUITE_BUDGET_S"
DEFAULT_BUDGET_S = 600.0


def _and_terms(markexpr: str) -> list[str]:
    """The ``and``-joined terms of a marker expression, whitespace-normalised and sorted."""
    return sorted(" ".join(t.split()) for t in markexpr.split(" and "))


def is_fast_selection(markexpr: str | None) -> bool:
    """Whether ``-m markexpr`` selects the fast suite (either order, any spacing)."""
    return _and_terms(" ".join((markexpr or "").split())) == _and_terms(FAST_SELECTION)


def fast_suite_budget_s(environ: dict[str, str]) -> float:
    """The budget in seconds from ``PREDIFLOW_FAST_SUITE_BUDGET_S`` (default 600).

    Raises:
        ValueError: the variable is set but is not a non-negative number.
    """
    raw = environ.get(BUDGET_ENV)
    if raw is None or raw.strip() == "":
        return DEFAULT_BUDGET_S
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{BUDGET_ENV}={raw!r} is not a number of seconds") from None
    if not value >= 0:
        raise ValueError(f"{BUDGET_ENV}={raw!r} must be >= 0 seconds")
    return value


def budget_overrun(elapsed_s: float, budget_s: float) -> str | None:
    """The failure message when the fast suite took longer than its budget, else ``None``."""
    if elapsed_s <= budget_s:
        return None
    return (
        f"fast suite took {elapsed_s:.1f} s, over its budget of {budget_s:.0f} s "
        f"({BUDGET_ENV}). Mark the slowest tests `slow` (pytest --durations=40 shows them) "
        "or make them faster."
    )


_SESSION_START = pytest.StashKey[float]()


def pytest_sessionstart(session: pytest.Session) -> None:
    import time

    session.config.stash[_SESSION_START] = time.perf_counter()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the fast suite (``-m "not slow and not gpu"``) when it ran past its budget."""
    import os
    import time

    if not is_fast_selection(session.config.getoption("markexpr", None)):
        return
    start = session.config.stash.get(_SESSION_START, None)
    if start is None:
        return
    message = budget_overrun(time.perf_counter() - start, fast_suite_budget_s(dict(os.environ)))
    if message is None:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_sep("=", "fast-suite budget exceeded", red=True)
        reporter.write_line(message)
    else:  # pragma: no cover - pytest always has a terminal reporter unless -p no:terminal
        import sys

        sys.stderr.write(message + "\n")
    if session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
