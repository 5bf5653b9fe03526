"""The "Pictures" section of ``tables.md``: each run's ``viz/`` PNG strips and GIFs.

``python -m prediflow.viz <run>`` leaves them in the run's ``viz/`` folder.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote

from prediflow.report.runs import RunGroup

PICTURE_SUFFIXES = (".png", ".gif")


def run_pictures(groups: Sequence[RunGroup]) -> list[tuple[str, list[Path]]]:
    """The pictures in every run's ``viz/`` folder (``python -m prediflow.viz``).

    Returns:
        ``(row label, files sorted by name)`` per run that has any, in the groups' order; the
        label gets the seed when a group has several runs.
    """
    out = []
    for group in groups:
        for run in group.runs:
            viz = run.path / "viz"
            files = sorted(
                f for f in viz.glob("*") if f.is_file() and f.suffix.lower() in PICTURE_SUFFIXES
            )
            if files:
                seed = run.config.get("seed")
                label = group.name if len(group.runs) == 1 else f"{group.name} (seed {seed})"
                out.append((label, files))
    return out


def pictures_markdown(entries: Sequence[tuple[str, Sequence[Path]]], base: Path) -> str:
    """A Markdown "Pictures" section: one line per run, links relative to ``base``.

    Args:
        entries: :func:`run_pictures`.
        base: the folder of the Markdown file (links must resolve from there).

    Returns:
        The section, or ``""`` without pictures.
    """
    if not entries:
        return ""
    lines = [
        "### Pictures",
        "",
        "Predictions on test windows (`python -m prediflow.viz <run>`): observed human black, "
        "truth green, samples in colours, robot grey, in the robot-base frame.",
        "",
    ]
    for label, files in entries:
        links = []
        for f in files:
            rel = Path(os.path.relpath(f.resolve(), base.resolve())).as_posix()
            links.append(f"[{f.name}]({quote(rel, safe='/=,')})")
        lines.append(f"- {label}: " + " · ".join(links))
    return "\n".join(lines) + "\n"
