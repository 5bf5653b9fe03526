"""Dataset statistics: ``python -m prediflow.data.describe data=hrc_sim [key=value ...]``.

Prints a compact summary: trials, frames, hours, trial lengths and windows per split, the
multimodal statistics the paper reports (share of test windows with a unique future, share with
fewer than 10 similar ones), event-type counts, the data checks, and for the simulator its
validation report and interaction probe. ``--json`` prints the full statistics as JSON instead,
``--json-out PATH`` also writes them to a file, and ``--no-checks`` skips the checks (the data
checks and the simulator's). Each stage logs when it starts, so a first run (which simulates and
caches the study) shows what it is doing.

The data checks (velocity outliers, tracking glitches, units) are those of
:mod:`prediflow.data.checks`; their thresholds are printed with them.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from prediflow.data.checks import check_trials

log = logging.getLogger(__name__)

#: The interaction probe's ridge penalties: each regression takes the best on val (the test
#: split is then the held-out one). One fixed penalty overfits small real sets.
PROBE_RIDGES = (1e-3, 1e-2, 1e-1, 1.0, 10.0)


def describe(dm: Any, with_checks: bool = True) -> dict[str, Any]:
    """Collect the statistics of a set-up datamodule into a dict.

    Args:
        dm: a set-up :class:`~prediflow.data.datamodule.HRCDataModule`.
        with_checks: run the data checks (``checks``: :func:`~prediflow.data.checks.check_trials`
            of the human and the robot / partner stream over every trial), for the simulator
            its validation, and for data with a robot or partner stream the interaction probe
            (:func:`~prediflow.data.probe.interaction_probe`).

    Returns:
        JSON-ready statistics (``render`` prints them).
    """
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
        if split == "ood" and not trials:  # a split only some data have: no empty row
            continue
        log.info("describing split %s (%d trials)", split, len(trials))
        frames = int(sum(t.n_frames for t in trials))
        row: dict[str, Any] = {
            "trials": len(trials),
            "subjects": sorted({t.subject for t in trials}),
            "frames": frames,
            "hours": frames / dm.fps / 3600.0,
        }
        if trials:
            seconds = np.array([t.n_frames / dm.fps for t in trials])
            row["trial_seconds"] = {
                "min": float(seconds.min()),
                "median": float(np.median(seconds)),
                "max": float(seconds.max()),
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
    if with_checks:
        all_trials = [t for ts in dm.trials.values() for t in ts]
        log.info("data checks: velocity, glitches and units of %d trials", len(all_trials))
        checks = {"human": check_trials(all_trials, "human")}
        robot = check_trials(all_trials, "robot")
        if robot is not None:
            checks["robot"] = robot
        out["checks"] = checks
    all_trials = [t for ts in dm.trials.values() for t in ts]
    if with_checks and dm.name.startswith("hrc_sim"):
        from prediflow.data.sim.validate import validate_trials

        log.info("simulator checks: motion plausibility of %d trials", len(all_trials))
        out["validation"] = validate_trials(all_trials)
    if with_checks and dm.has_robot and all(t.robot is not None for t in all_trials):
        from prediflow.data.probe import interaction_probe

        log.info("interaction probe: ridge regressions, human-only vs + the %s", stream_word(dm))
        out["probe"] = interaction_probe(
            all_trials,
            t_obs=dm.spec.t_obs,
            t_pred=dm.spec.t_pred,
            n_dct=dm.n_dct,
            # the evaluation's val / test / ood windows, so the ADEs compare with its tables
            stride=dm.stride,
            max_windows=dm.max_eval_windows,
            ridge=PROBE_RIDGES if any(t.split == "val" for t in all_trials) else 1e-2,
        )
        out["probe_stream"] = stream_word(dm)
    return out


def stream_word(dm: Any) -> str:
    """What the second stream is, in words: ``robot`` (the simulator, HRC data) or ``partner``
    (human-human data such as the handovers, whose giver fills the robot slot)."""
    return "partner" if "handover" in str(dm.name) else "robot"


def compact_items(values: Mapping[str, Any], digits: int = 3) -> str:
    """``"a 0.00265, b 24, c yes"``: a flat dict on one line, numbers to ``digits`` figures."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, int | np.integer):
            return str(int(v))
        if isinstance(v, float | np.floating):
            return f"{float(v):.{digits}g}"
        return str(v)

    return ", ".join(f"{k} {fmt(v)}" for k, v in values.items() if not isinstance(v, Mapping))


def probe_lines(probe: Mapping[str, Any], stream: str = "robot") -> list[str]:
    """One line per probe split (ADE without / with the robot, relative gain) + per-event gains.

    Args:
        probe: :func:`~prediflow.data.probe.interaction_probe` output,
            ``{split: {"ade_human", "ade_robot", "gain", "n", "per_event": {event: {...}}}}``.
        stream: what the second stream is called (``robot`` or ``partner``).
    """
    lines = []
    for split, row in probe.items():
        if not isinstance(row, Mapping) or "ade_human" not in row:
            continue
        lines.append(
            f"  {split}: ADE human-only {row['ade_human']:.3f} m, with {stream} "
            f"{row['ade_robot']:.3f} m, gain {100 * row['gain']:.1f} % ({row['n']} windows)"
            + ridge_note(row)
        )
    pooled = "heldout" if "heldout" in probe else next(iter(probe), None)
    for split in dict.fromkeys([pooled, "ood"]):
        row = probe.get(split) if split is not None else None
        events = row.get("per_event") if isinstance(row, Mapping) else None
        if events:
            gains = ", ".join(f"{e} {100 * v['gain']:.1f} % ({v['n']})" for e, v in events.items())
            lines.append(f"  gain by event ({split}): {gains}")
    return lines


def ridge_note(row: Mapping[str, Any]) -> str:
    """``", ridge 0.1 / 1"`` (human-only / with the second stream) where the probe says."""
    if "ridge_human" not in row:
        return ""
    return f", ridge {row['ridge_human']:g} / {row['ridge_robot']:g}"


def _pct(part: int, whole: int) -> str:
    return f"{100 * part / whole:.2f} %" if whole else "-"


def _m(value: float | None, digits: int = 3) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}g} m"


def check_lines(checks: Mapping[str, Any]) -> list[str]:
    """The data checks as a few lines per stream (:func:`check_trials` results).

    Args:
        checks: ``{"human": ..., "robot": ...}``, either may be missing or None.
    """
    lines = []
    for stream, c in checks.items():
        if not c:
            continue
        rates = "/".join(f"{f:g}" for f in c["checked_fps"])
        who = "human" if stream == "human" else "robot / partner slot"
        if c.get("robot_names"):
            who += f" ({', '.join(c['robot_names'])})"
        lines.append(
            f"data checks, {who} ({c['trials']} trials, {c['steps']} frame steps at {rates} Hz):"
        )
        peak = f"peak {c['peak_speed']:.3g} m/s"
        if c.get("peak_joint") is not None:
            peak += f" ({c['peak_joint']}, {c['peak_trial']})"
        lines.append(
            f"  velocity: {c['outliers']} steps ({_pct(c['outliers'], c['steps'])}) with a joint "
            f"faster than {c['max_speed']:g} m/s; {peak}"
        )
        glitch = (
            f"  glitches: {c['repeated']} repeated frames (longest frozen run "
            f"{c['longest_frozen_run']}), {c['nonfinite']} non-finite and {c['zero']} zero "
            f"joints, {c['spikes']} spike frames (a joint > {c['spike_m']:g} m off its "
            "neighbours' midpoint)"
        )
        if c.get("fixed_at_origin"):
            glitch += f"; {c['fixed_at_origin']} keypoint(s) fixed at the origin"
        if stream != "human" and c["repeated"]:
            glitch += " (a robot at rest repeats frames)"
        lines.append(glitch)
        ext = c.get("extent_m") or {}
        body = "body " if stream == "human" else ""
        units = (
            f"  units: {body}extent {_m(ext.get('min'))} - {_m(ext.get('max'))} (median "
            f"{_m(ext.get('median'))}): {c['units']}"
        )
        if c["off_scale_trials"]:
            off = ", ".join(c["off_scale_trials"][:3])
            units += f"; off the metre range: {len(c['off_scale_trials'])} trials ({off}, ...)"
        bones = c.get("bone_std_m")
        if bones and bones.get("median") is not None:
            units += (
                f"; bone length std median {_m(bones['median'], 2)}, max "
                f"{_m(bones['max'], 2)} ({bones['worst_bone']})"
            )
        lines.append(units)
        if c.get("worst_trials"):
            worst = ", ".join(
                f"{tid} ({v['outliers']} fast, {v['spikes']} spikes)"
                for tid, v in c["worst_trials"].items()
            )
            lines.append(f"  most flagged: {worst}")
    return lines


def trajectory_line(splits: Mapping[str, Any]) -> str | None:
    """``"trial lengths (s, min / median / max): train 2.8 / 3.9 / 6.5, ..."``, or None."""
    parts = [
        f"{split} {s['min']:.1f} / {s['median']:.1f} / {s['max']:.1f}"
        for split, row in splits.items()
        if (s := row.get("trial_seconds"))
    ]
    return "trial lengths (s, min / median / max): " + ", ".join(parts) if parts else None


def render(stats: dict[str, Any], console: Console) -> None:
    """Print :func:`describe`'s statistics compactly (a table and a few lines)."""
    table = Table(
        title=f"dataset {stats['name']} ({stats['fps']:g} Hz, J={stats['n_joints']}, "
        f"T_o={stats['t_obs']}, T_p={stats['t_pred']}, "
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
    trajectories = trajectory_line(stats["splits"])
    if trajectories:
        console.print(trajectories, soft_wrap=True)
    for split, row in stats["splits"].items():
        if "event_windows" in row:
            items = compact_items(row["event_windows"])
            console.print(f"{split} windows by event: {items}", soft_wrap=True)
    for line in check_lines(stats.get("checks") or {}):
        console.print(line, soft_wrap=True)
    if "validation" in stats:
        console.print(f"simulator checks: {compact_items(stats['validation'])}", soft_wrap=True)
    if "probe" in stats:
        stream = stats.get("probe_stream", "robot")
        console.print(
            f"interaction probe (ridge regression, future ADE without / with the {stream}):"
        )
        for line in probe_lines(stats["probe"], stream):
            console.print(line, soft_wrap=True)


def parse_args(args: list[str]) -> tuple[list[str], bool, bool, Path | None]:
    """``(overrides, as_json, no_checks, json_out)`` from the command line.

    Raises:
        SystemExit: for an unknown ``--`` flag or ``--json-out`` without a path.
    """
    overrides, as_json, no_checks, json_out = [], False, False, None
    rest = iter(args)
    for arg in rest:
        if arg == "--json":
            as_json = True
        elif arg == "--no-checks":
            no_checks = True
        elif arg == "--json-out" or arg.startswith("--json-out="):
            value = arg.split("=", 1)[1] if "=" in arg else next(rest, None)
            if not value:
                raise SystemExit("--json-out needs a file path")
            json_out = Path(value)
        elif arg.startswith("--"):
            raise SystemExit(f"unknown option {arg}; use --json, --json-out PATH, --no-checks")
        else:
            overrides.append(arg)
    return overrides, as_json, no_checks, json_out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """CLI: Hydra-style overrides (``data=hrc_sim_tiny``) and the flags of the module docstring."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from prediflow.data.catalog import conf_dir

    overrides, as_json, no_checks, json_out = parse_args(
        list(sys.argv[1:] if argv is None else argv)
    )
    if not logging.getLogger().handlers:  # run as a script: stage lines on stderr
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%X")
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    start = time.perf_counter()
    log.info("loading dataset %s (simulated and cached on first use)", cfg.data.name)
    dm = instantiate(cfg.data)
    dm.setup()
    stats = describe(dm, with_checks=not no_checks)
    log.info("described %s in %.0f s", cfg.data.name, time.perf_counter() - start)
    text = json.dumps(stats, default=float, indent=1)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(text)
        log.info("statistics written to %s", json_out)
    console = Console()
    if as_json:
        console.print_json(text)
    else:
        render(stats, console)
    return stats


if __name__ == "__main__":
    main()
