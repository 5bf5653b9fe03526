"""Which run groups fill a table, in which order, and where their numbers come from."""

from __future__ import annotations

from collections.abc import Sequence

from prediflow.report.cells import METRICS, PER_JOINT, Cell, Getter, Row, has_bmw
from prediflow.report.runs import RunGroup, Stat

# Row order of the predictors (Table II, calibration).
PREDICTOR_ORDER = ("dlow", "humanmac", "transfusion", "swiftdiff")
# Row order of Table II: predictors, honest baselines, refiners, and PrediFlow last (as the paper).
REFINER_ORDER = (
    ("flow", False),
    ("det", True),
    ("det", False),
    ("gcn", False),
    ("gcn", True),
    ("flow", True),
)


def getter(group: RunGroup, prefix: str) -> Getter:
    """The group's numbers under ``prefix`` (e.g. ``test/``), by the rest of the key."""
    return lambda key: group.get(prefix + key)


def bmw_metrics(groups: Sequence[RunGroup]) -> tuple[str, ...]:
    """The B/M/W metrics of the tables: ``METRICS``, with MPJPE after ADE when any run has it."""
    has = any(k.rsplit("/", 1)[-1].startswith(f"{PER_JOINT}_") for g in groups for k in g.stats)
    return ("ade", PER_JOINT, *METRICS[1:]) if has else METRICS


def group_row(group: RunGroup, cells: list[Cell], **kw: bool) -> Row:
    """A row named after the group, with its number of seeds."""
    return Row(group.name, cells, n_seeds=len(group.runs), **kw)


def config_value(group: RunGroup, key: str, default: object = None) -> object:
    """The group's shared config value of ``key``."""
    return group.config.get(key, default)


def refiner_of(group: RunGroup) -> str:
    """The group's refiner, lower case (``none`` for a predictor-only run)."""
    return str(config_value(group, "refiner") or "none").lower()


def matches(group: RunGroup, refiner: str, robot_cond: bool, agg: str) -> bool:
    """Whether the group is the run of this refiner, robot conditioning and aggregation."""
    return (
        refiner_of(group) == refiner
        and bool(config_value(group, "robot_cond", False)) == robot_cond
        and str(config_value(group, "agg", "mean")) == agg
    )


def predictor_source(
    group: RunGroup, groups: Sequence[RunGroup], split: str
) -> tuple[Getter, RunGroup] | None:
    """Raw-predictor numbers for ``group``: its ``baselines.predictor`` block, else a none run."""
    # The baselines block is computed on the test windows only.
    if split == "test" and group.has_prefix("baselines/predictor/"):
        return getter(group, "baselines/predictor/"), group
    pred = config_value(group, "predictor")
    for g in groups:
        if (
            refiner_of(g) == "none"
            and config_value(g, "predictor") == pred
            and has_bmw(getter(g, f"{split}/"))
        ):
            return getter(g, f"{split}/"), g
    return None


def inference_time(group: RunGroup) -> Stat | None:
    """The pipeline's inference time: ``timing/total_s``, else predictor + refiner times."""
    total = group.get("timing/total_s")
    if total is not None:
        return total
    parts = [group.get("timing/predictor_s"), group.get("timing/refiner_s")]
    parts = [p for p in parts if p is not None]
    return Stat(sum(p.mean for p in parts), 0.0, 1) if parts else None


def predictor_rank(group: RunGroup) -> int:
    """The group's predictor's place in :data:`PREDICTOR_ORDER` (unknown ones last)."""
    p = str(config_value(group, "predictor", ""))
    return PREDICTOR_ORDER.index(p) if p in PREDICTOR_ORDER else len(PREDICTOR_ORDER)


def refiner_rank(group: RunGroup) -> int:
    """The group's (refiner, robot_cond) place in :data:`REFINER_ORDER` (unknown ones last)."""
    key = (refiner_of(group), bool(config_value(group, "robot_cond", False)))
    return REFINER_ORDER.index(key) if key in REFINER_ORDER else len(REFINER_ORDER)
