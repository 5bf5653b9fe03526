"""Hydra callbacks (``hydra.callbacks``), run by Hydra around a run or a sweep."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback


class MakeDirs(Callback):
    """Create folders before a sweep starts (e.g. the one holding the Optuna sqlite study).

    Args:
        dirs: folders to create (parents included); existing ones are left alone.
    """

    def __init__(self, dirs: list[str]) -> None:
        self.dirs = [Path(d) for d in dirs]

    def _make(self) -> None:
        for d in self.dirs:
            d.mkdir(parents=True, exist_ok=True)

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        self._make()

    def on_run_start(self, config: Any, **kwargs: Any) -> None:
        self._make()
