"""The ``hydra/sweeper=optuna`` plugin class; the study logic is in ``_study`` (imports Optuna)."""

from __future__ import annotations

import importlib.util
import warnings
from typing import Any

from hydra.plugins.sweeper import Sweeper
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig

# Importing config registers hydra/sweeper=optuna whichever module Hydra's plugin scan loads
# first.
from hydra_plugins.prediflow_optuna_sweeper import config as _config  # noqa: F401

if importlib.util.find_spec("hydra_plugins.hydra_optuna_sweeper") is not None:
    # Both plugins register hydra/sweeper=optuna, and the one Hydra scans last wins.
    warnings.warn(
        "hydra-optuna-sweeper is installed next to prediflow's Optuna sweeper and may take over "
        "hydra/sweeper=optuna; uninstall it (pip uninstall hydra-optuna-sweeper)",
        stacklevel=1,
    )


class OptunaSweeper(Sweeper):
    """Hydra sweeper that asks Optuna for trials and launches them in batches of ``n_jobs``.

    Every trial is one Hydra job run by the configured launcher (basic, joblib, submitit), whose
    job number is the trial number. The task function returns the objective: a float, or a
    sequence of floats for several ``directions``. See ``config.OptunaSweeperConf`` for the
    arguments and ``_study.run_study`` for resumption.
    """

    def __init__(
        self,
        sampler: Any,
        direction: Any,
        directions: Any,
        storage: str | None,
        study_name: str | None,
        n_trials: int,
        n_jobs: int,
        params: Any,
        objectives: Any,
    ) -> None:
        self.settings: dict[str, Any] = dict(
            sampler=sampler,
            direction=direction,
            directions=directions,
            storage=storage,
            study_name=study_name,
            n_trials=n_trials,
            n_jobs=n_jobs,
            params=params,
            objectives=objectives,
        )
        self.hydra_context: HydraContext | None = None
        self.config: DictConfig | None = None
        self.launcher: Any = None

    def setup(
        self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig
    ) -> None:
        """Keep the context and instantiate the launcher (``hydra/launcher``)."""
        from hydra.core.plugins import Plugins

        self.hydra_context = hydra_context
        self.config = config
        self.launcher = Plugins.instance().instantiate_launcher(
            hydra_context=hydra_context, task_function=task_function, config=config
        )

    def sweep(self, arguments: list[str]) -> Any:
        """Run the study until it has ``n_trials`` complete trials; return the job results."""
        from hydra_plugins.prediflow_optuna_sweeper._study import run_study

        assert self.config is not None and self.launcher is not None
        return run_study(self, arguments)
