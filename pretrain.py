"""Hydra entry point: `python pretrain.py [overrides]` (see conf/pretrain.yaml)."""

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="conf", config_name="pretrain")
def main(cfg: DictConfig) -> float | None:
    """Run the pretrain task, log its results table; return what an Optuna sweep optimises."""
    from prediflow.tasks.common import report_results
    from prediflow.tasks.pretrain import run
    from prediflow.tasks.sweep import objective

    metrics, _ = run(cfg)
    if "rank" in metrics:  # a DDP rank other than 0: rank 0 reports and returns the objective
        return None
    report_results(metrics, cfg.paths.output_dir)
    return objective(cfg, metrics)


if __name__ == "__main__":
    main()
