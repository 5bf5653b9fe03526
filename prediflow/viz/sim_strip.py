"""Pick and draw the frames of one interaction: ``python -m prediflow.viz.sim_strip``.

The command-line front end of :func:`prediflow.data.sim.render.render_strip` (it loads a dataset
config, which the simulator package itself never does).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from prediflow.data.sim.render import render_strip
from prediflow.data.trial import Trial


def event_frames(trial: Trial, event: str, n: int = 5, lead_s: float = 1.0) -> list[int]:
    """``n`` evenly spaced frames from ``lead_s`` before the first ``event`` segment to its end.

    Raises:
        ValueError: the trial has no event labels, or never shows ``event``.
    """
    if trial.events is None or trial.event_names is None:
        raise ValueError("the trial has no event labels")
    if event not in trial.event_names:
        raise ValueError(f"unknown event {event!r}; the vocabulary is {trial.event_names}")
    hit = np.flatnonzero(trial.events == trial.event_names.index(event))
    if len(hit) == 0:
        raise ValueError(f"the trial never shows {event!r}")
    start = int(hit[0])
    stop = start
    while stop + 1 < trial.n_frames and trial.events[stop + 1] == trial.events[start]:
        stop += 1
    first = max(start - int(round(lead_s * trial.fps)), 0)
    return np.linspace(first, stop, n).round().astype(int).tolist()


def main(argv: list[str] | None = None) -> Path:
    """CLI: ``python -m prediflow.viz.sim_strip [--trial I] [--event E] [--out PNG]``.

    Renders the first ``E`` (default ``handover_r2h``) of trial ``I`` of the default study, as
    in ``docs/hrc_sim.png``.
    """
    import argparse

    from prediflow.data import load_trials

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--event", default="handover_r2h")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--out", default="docs/hrc_sim.png")
    ap.add_argument("--data", default="hrc_sim", help="dataset config name")
    args = ap.parse_args(argv)
    trials = load_trials(args.data)
    if not 0 <= args.trial < len(trials):
        raise SystemExit(f"--trial must be in [0, {len(trials)}), got {args.trial}")
    trial = trials[args.trial]
    frames = event_frames(trial, args.event, args.frames)
    title = f"{args.data} trial {args.trial} ({trial.subject}): {args.event}"
    out = render_strip(trial, frames, args.out, title=title)
    print(f"wrote {out} (frames {frames})")
    return out


if __name__ == "__main__":
    main()
