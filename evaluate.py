"""Hydra entry point: `python evaluate.py [overrides]` (see conf/evaluate.yaml)."""

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> float | None:
    """Run the evaluate task; return the value an Optuna sweep optimises (if configured)."""
    from prediflow.tasks.evaluate import run
    from prediflow.tasks.sweep import objective

    metrics, _ = run(cfg)
    return objective(cfg, metrics)


if __name__ == "__main__":
    main()
