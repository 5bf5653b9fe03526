"""Shared fixtures: the TINY run configuration (STYLE.md §7) composed in-process."""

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
