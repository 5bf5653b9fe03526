"""The format-independent table model and the vocabulary of its headers.

A :class:`Table` is columns and rows of :class:`Cell` s (numbers over seeds, or a text); the
builders (:mod:`prediflow.report.tables`, :mod:`prediflow.report.breakdowns`) fill it and the
renderers (:mod:`prediflow.report.render`) print it, so neither knows the other. A table that
could not be built is an :class:`Omitted`.

Units. ADE, FDE, MMADE, MMFDE, their horizon errors and APD are the paper's **whole-pose L2**
norm (:data:`UNITS_NOTE`); MPJPE is the per-joint mean error (:data:`MPJPE_NOTE`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from prediflow.report.runs import Stat

# The whole-pose metrics every run reports; the per-joint one joins them when a run has it.
METRICS = ("ade", "fde", "mmade", "mmfde")
PER_JOINT = "mpjpe"
PARTS = ("best", "median", "worst")
METRIC_LABELS = {
    "ade": "ADE",
    "fde": "FDE",
    "mmade": "MMADE",
    "mmfde": "MMFDE",
    PER_JOINT: "MPJPE",
}
WHOLE_POSE = "whole-pose L2, m"
UNITS_NOTE = (
    "Whole-pose L2 (ADE, FDE, MMADE, MMFDE, APD): per frame, the L2 norm of the flattened "
    "pose difference over all J joints x 3 coordinates, in metres; not a per-joint error (up "
    "to sqrt(J) times the mean per-joint error)."
)
MPJPE_NOTE = (
    " MPJPE: mean over joints and frames of each joint's 3-D Euclidean error, in metres; like "
    "ADE, B/M/W is the min / lower median / max over samples, each metric choosing its own "
    "sample."
)

Getter = Callable[[str], "Stat | None"]


@dataclass(frozen=True)
class Column:
    """A table column: a header and the parts of each cell (B/M/W, or one value)."""

    header: str
    parts: tuple[str, ...] = ("value",)
    fmt: str = ".3f"
    bold_min: bool = True  # bold the lowest value per part (off where lower is not better)


@dataclass
class Cell:
    """One cell: numbers (one per column part) or a text, with per-part bold flags."""

    values: tuple[Stat | None, ...] = ()
    text: str | None = None
    percent: bool = False
    bold: tuple[bool, ...] = ()


@dataclass
class Row:
    """A table row; ``section`` draws a rule above it (LaTeX ``\\midrule``)."""

    label: str
    cells: list[Cell]
    section: bool = False
    compare: bool = True  # take part in "best per column" bolding
    n_seeds: int = 1  # shown after the label in Markdown / LaTeX when > 1


@dataclass
class Table:
    """A rendered-format-independent table."""

    key: str
    title: str
    columns: list[Column]
    rows: list[Row] = field(default_factory=list)
    note: str = ""

    def bold_best(self) -> None:
        """Bold the lowest mean of every numeric column part among rows with ``compare``."""
        for c, col in enumerate(self.columns):
            if not col.bold_min:
                continue
            for p in range(len(col.parts)):
                vals = [
                    (r.cells[c].values[p].mean, r)
                    for r in self.rows
                    if r.compare
                    and len(r.cells[c].values) > p
                    and r.cells[c].values[p] is not None
                ]
                if len(vals) < 2:
                    continue
                best = min(v for v, _ in vals)
                for v, r in vals:
                    cell = r.cells[c]
                    flags = list(cell.bold) or [False] * len(cell.values)
                    flags[p] = flags[p] or v == best
                    cell.bold = tuple(flags)


@dataclass(frozen=True)
class Omitted:
    """A table that could not be built, with the one-line reason."""

    key: str
    title: str
    reason: str


Item = Table | Omitted


def unit_label(metric: str) -> str:
    """The unit of a metric's header: ``"m"`` for MPJPE, ``"whole-pose L2, m"`` otherwise."""
    return "m" if metric == PER_JOINT else WHOLE_POSE


def units_note(metrics: Sequence[str]) -> str:
    """The units note of a table with these B/M/W metrics (MPJPE's sentence when it has it)."""
    return UNITS_NOTE + (MPJPE_NOTE if PER_JOINT in metrics else "")


def join_notes(*notes: str) -> str:
    """The non-empty notes, joined by spaces."""
    return " ".join(n for n in notes if n)


def bmw_columns(metrics: Sequence[str] = METRICS) -> list[Column]:
    """One ``<METRIC>-B/M/W (unit)`` column per metric."""
    return [Column(f"{METRIC_LABELS[m]}-B/M/W ({unit_label(m)})", PARTS) for m in metrics]


def bmw_cells(get: Getter, metrics: Sequence[str] = METRICS) -> list[Cell]:
    """The B/M/W cells of ``get`` (``<metric>_<best|median|worst>`` keys), one per metric."""
    return [Cell(tuple(get(f"{m}_{p}") for p in PARTS)) for m in metrics]


def has_bmw(get: Getter) -> bool:
    """Whether ``get`` has any whole-pose B/M/W number."""
    return any(get(f"{m}_{p}") is not None for m in METRICS for p in PARTS)
