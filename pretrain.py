"""Hydra entry point: `python pretrain.py [overrides]` (see conf/pretrain.yaml)."""

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="conf", config_name="pretrain")
def main(cfg: DictConfig) -> float | None:
    """Run the pretrain task; return the value an Optuna sweep optimises (if configured)."""
    from prediflow.tasks.pretrain import run
    from prediflow.tasks.sweep import objective

    metrics, _ = run(cfg)
    return objective(cfg, metrics)


if __name__ == "__main__":
    main()
