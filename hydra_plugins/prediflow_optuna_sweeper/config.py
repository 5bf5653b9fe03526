"""Config nodes: ``hydra/sweeper: optuna``; ``hydra/sweeper/sampler: tpe``, ``random``, ``grid``.

Structured configs, so a misspelt ``hydra.sweeper.*`` key fails when the config is composed.
Sampler keys left ``null`` are not passed to the sampler, which then uses Optuna's own default
(those defaults differ between Optuna 4 and 5, e.g. TPE's ``multivariate``).
"""

# No ``from __future__ import annotations``: Hydra's plugin scan runs this module before it is
# in sys.modules, and dataclasses cannot resolve string annotations then.
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore

PROVIDER = "prediflow_optuna_sweeper"


@dataclass
class TPESamplerConf:
    """``optuna.samplers.TPESampler``, single- or multi-objective (no patch since Optuna 3.0.2)."""

    _target_: str = "optuna.samplers.TPESampler"
    seed: int | None = None
    n_startup_trials: int = 10
    n_ei_candidates: int = 24
    multivariate: bool | None = None
    # Penalises running trials so that the n_jobs trials of one batch spread out.
    constant_liar: bool | None = None


@dataclass
class RandomSamplerConf:
    """``optuna.samplers.RandomSampler``."""

    _target_: str = "optuna.samplers.RandomSampler"
    seed: int | None = None


@dataclass
class GridSamplerConf:
    """Optuna's ``GridSampler`` without its ``study.stop()``: each ``choice`` point once.

    The grid is the sweep's own ``params`` (each must be a ``choice``); the sweeper fills
    ``search_space`` from them, so it is not set here. ``seed`` shuffles the visiting order.
    """

    _target_: str = "hydra_plugins.prediflow_optuna_sweeper._study.AskTellGridSampler"
    seed: int | None = None


@dataclass
class OptunaSweeperConf:
    """``hydra.sweeper`` of ``hydra/sweeper=optuna``.

    ``n_trials`` is the study's total of ``COMPLETE`` trials, so rerunning a sweep on a stored
    study (``storage``) finishes it. ``storage`` is ``null`` (in memory), an RDB URL
    (``sqlite:///path/optuna.db``) or ``journal:///path/optuna.log`` (Optuna's journal file,
    for shared cluster filesystems). Give ``direction`` (one name, or a list for several
    objectives) or ``directions`` (a list), not both; neither means ``minimize``. ``params``
    maps override keys to Hydra's sweep grammar (``interval``, ``range``, ``choice``, ``a,b``,
    ``tag(log, ...)``, ``tag(int, interval(...))``); a plain value is passed to every trial.
    ``objectives`` names the objectives in ``optimization_results.yaml`` (e.g.
    ``${optimized_metric}``).
    """

    _target_: str = "hydra_plugins.prediflow_optuna_sweeper.optuna_sweeper.OptunaSweeper"
    # The sweeper builds the sampler itself, once it knows the study (seed offset on resume).
    _recursive_: bool = False
    # _self_ first, so the sampler group fills ``sampler`` instead of this node's ``None``.
    defaults: list[Any] = field(default_factory=lambda: ["_self_", {"sampler": "tpe"}])
    sampler: Any = None
    direction: Any = None
    directions: list[str] | None = None
    storage: str | None = None
    study_name: str | None = None
    n_trials: int = 20
    n_jobs: int = 1
    params: dict[str, Any] | None = None
    objectives: Any = None


cs = ConfigStore.instance()
cs.store(group="hydra/sweeper", name="optuna", node=OptunaSweeperConf, provider=PROVIDER)
cs.store(group="hydra/sweeper/sampler", name="tpe", node=TPESamplerConf, provider=PROVIDER)
cs.store(group="hydra/sweeper/sampler", name="random", node=RandomSamplerConf, provider=PROVIDER)
cs.store(group="hydra/sweeper/sampler", name="grid", node=GridSamplerConf, provider=PROVIDER)
