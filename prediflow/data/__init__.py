"""Trials, readers, the HRC simulator, windows and the Lightning DataModule."""

from prediflow.data.trial import Skeleton, Trial, load_trial_dir, save_trial_dir

__all__ = ["Skeleton", "Trial", "load_trial_dir", "save_trial_dir", "load_trials"]


def load_trials(name: str, **overrides):  # noqa: ANN201 - re-exported lazily (imports Hydra)
    """Load a dataset by its ``conf/data/<name>.yaml`` name (see ``prediflow.data.catalog``)."""
    from prediflow.data.catalog import load_trials as _load

    return _load(name, **overrides)
