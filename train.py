"""Hydra entry point: `python train.py [overrides]` (see conf/train.yaml)."""

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
def main(cfg: DictConfig) -> float | None:
    """Run the train task; return the value an Optuna sweep optimises (if configured)."""
    from prediflow.tasks.sweep import objective
    from prediflow.tasks.train import run

    metrics, _ = run(cfg)
    return objective(cfg, metrics)


if __name__ == "__main__":
    main()
