"""What every report figure shares: run families, one distinct style per run, outside legends.

The figures are meant to be read at their committed size (``docs/``): few lines per panel (one
panel per family of runs), a (colour, line style) pair that no two runs of a figure share, the
legend beside the axes instead of over the data, and tick labels of at least 8 points.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from matplotlib.axes import Axes
from matplotlib.legend import Legend

#: The ten colours of matplotlib's default cycle, then line styles: the i-th run of a figure
#: gets colour ``i % 10`` and line style ``i // 10``, so 40 runs never share a pair.
COLORS = tuple(f"C{i}" for i in range(10))
LINESTYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
TICK_SIZE = 8
LEGEND_SIZE = 8

# config.refiner -> family title, in panel order (unknown refiners follow, by name).
FAMILIES = {
    "none": "predictors alone",
    "flow": "flow refiners (PrediFlow and variants)",
    "det": "deterministic refiners",
    "gcn": "GCN refiners",
    "meanflow": "MeanFlow refiners",
    "energy": "energy refiners",
}


@dataclass(frozen=True)
class LineStyle:
    """How one run is drawn: ``ax.plot(x, y, **style.kwargs())``."""

    color: str
    linestyle: str
    marker: str

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``Axes.plot``."""
        return {"color": self.color, "linestyle": self.linestyle, "marker": self.marker}


def run_styles(names: Iterable[str]) -> dict[str, LineStyle]:
    """One style per distinct name, in first-seen order; no two share (colour, line style).

    Args:
        names: run labels (repeats get the style of their first occurrence).

    Returns:
        ``name -> LineStyle``.
    """
    out: dict[str, LineStyle] = {}
    for name in names:
        if name in out:
            continue
        i = len(out)
        ls = LINESTYLES[(i // len(COLORS)) % len(LINESTYLES)]
        out[name] = LineStyle(COLORS[i % len(COLORS)], ls, MARKERS[i % len(MARKERS)])
    return out


def family_of(config: Mapping[str, Any]) -> str:
    """The family title of a run's ``config`` block (its refiner kind)."""
    refiner = str(config.get("refiner") or "none").lower()
    return FAMILIES.get(refiner, f"{refiner} refiners")


def family_order(family: str) -> tuple[int, str]:
    """Sort key: the order of :data:`FAMILIES`, then unknown families by name."""
    titles = list(FAMILIES.values())
    return (titles.index(family) if family in titles else len(titles), family)


def by_family(items: Sequence[Any], family: Any) -> list[tuple[str, list[Any]]]:
    """Split ``items`` into ``(family title, members)`` in :func:`family_order`.

    Args:
        items: anything; ``family(item)`` names its family.
        family: the function giving an item's family title.
    """
    out: dict[str, list[Any]] = {}
    for item in items:
        out.setdefault(family(item), []).append(item)
    return sorted(out.items(), key=lambda kv: family_order(kv[0]))


def legend_outside(ax: Axes, **kwargs: Any) -> Legend | None:
    """Put ``ax``'s legend to the right of the axes, outside them (None without labels)."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    return ax.legend(
        handles,
        labels,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        fontsize=LEGEND_SIZE,
        frameon=False,
        **kwargs,
    )


def readable_ticks(ax: Axes) -> None:
    """Tick labels of :data:`TICK_SIZE` points and a light grid."""
    ax.tick_params(labelsize=TICK_SIZE)
    ax.grid(alpha=0.3)


def wrap(text: str, width: int) -> str:
    """Break ``text`` into lines of at most about ``width`` characters, at spaces."""
    lines: list[str] = []
    for word in text.split():
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += f" {word}"
        else:
            lines.append(word)
    return "\n".join(lines)
