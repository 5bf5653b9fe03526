"""``hydra/sweeper=optuna``: a Hydra sweeper on Optuna's ask/tell API (Optuna >= 4).

Hydra imports every public module of the ``hydra_plugins`` namespace package at start-up, even
for single runs, so this package keeps Optuna out of its public modules: ``config`` registers the
config nodes, ``optuna_sweeper`` holds the plugin class, and the private ``_study`` and
``_search_space`` (which Hydra's plugin scan skips) import Optuna when a sweep starts.
"""
