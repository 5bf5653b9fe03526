"""Dataset statistics: ``python -m prediflow.data.describe data=hrc_sim [key=value ...]``.

Prints trials, frames, hours and windows per split, the multimodal statistics the paper reports
(share of test windows with a unique future, share with fewer than 10 similar ones), event-type
counts, and for the simulator its validation report and interaction probe.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table


def describe(dm: Any, with_checks: bool = True) -> dict[str, Any]:
    """Collect the statistics of a set-up datamodule into a dict."""
    from prediflow.data.multimodal import multimodal_stats

    out: dict[str, Any] = {
        "name": dm.name,
        "fps": dm.fps,
        "t_obs": dm.spec.t_obs,
        "t_pred": dm.spec.t_pred,
        "n_joints": dm.n_joints,
        "has_robot": dm.has_robot,
        "splits": {},
    }
    for split, trials in dm.trials.items():
        frames = int(sum(t.n_frames for t in trials))
        row: dict[str, Any] = {
            "trials": len(trials),
            "subjects": sorted({t.subject for t in trials}),
            "frames": frames,
            "hours": frames / dm.fps / 3600.0,
        }
        if split in dm.eval_windows:
            row["windows"] = len(dm.eval_windows[split])
            row["multimodal"] = multimodal_stats(dm.multimodal(split))
            groups = dm.groups(split)
            if groups is not None:
                names, counts = np.unique(groups, return_counts=True)
                row["event_windows"] = {str(n): int(c) for n, c in zip(names, counts, strict=True)}
        else:
            row["windows"] = int(sum(max(t.n_frames - dm.spec.total + 1, 0) for t in trials))
        out["splits"][split] = row
    if with_checks and dm.name.startswith("hrc_sim"):
        from prediflow.data.sim.probe import interaction_probe
        from prediflow.data.sim.validate import validate_trials

        all_trials = [t for ts in dm.trials.values() for t in ts]
        out["validation"] = validate_trials(all_trials)
        out["probe"] = interaction_probe(
            all_trials, t_obs=dm.spec.t_obs, t_pred=dm.spec.t_pred, n_dct=dm.n_dct
        )
    return out


def _render(stats: dict[str, Any], console: Console) -> None:
    table = Table(
        title=f"dataset {stats['name']} ({stats['fps']:g} Hz, J={stats['n_joints']}, "
        f"robot={'yes' if stats['has_robot'] else 'no'})"
    )
    for col in (
        "split",
        "trials",
        "subjects",
        "frames",
        "hours",
        "windows",
        "unique future",
        "< 10 similar",
    ):
        table.add_column(col)
    for split, row in stats["splits"].items():
        mm = row.get("multimodal", {})
        table.add_row(
            split,
            str(row["trials"]),
            str(len(row["subjects"])),
            str(row["frames"]),
            f"{row['hours']:.2f}",
            str(row["windows"]),
            f"{100 * mm['share_unique_future']:.2f} %" if mm else "-",
            f"{100 * mm['share_few_similar']:.2f} %" if mm else "-",
        )
    console.print(table)
    for split, row in stats["splits"].items():
        if "event_windows" in row:
            console.print(f"{split} windows by predicted event: {row['event_windows']}")
    for key in ("validation", "probe"):
        if key in stats:
            console.print(f"[bold]{key}[/bold]")
            console.print_json(json.dumps(stats[key], default=float))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """CLI: Hydra-style overrides, e.g. ``data=hrc_sim_tiny``; ``--json`` prints JSON only."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from prediflow.data.catalog import conf_dir

    args = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in args
    no_checks = "--no-checks" in args
    overrides = [a for a in args if not a.startswith("--")]
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    dm = instantiate(cfg.data)
    dm.setup()
    stats = describe(dm, with_checks=not no_checks)
    console = Console()
    if as_json:
        console.print_json(json.dumps(stats, default=float))
    else:
        _render(stats, console)
    return stats


if __name__ == "__main__":
    main()
