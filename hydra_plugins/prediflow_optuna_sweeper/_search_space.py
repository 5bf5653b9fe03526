"""Hydra's sweep grammar, parsed by Hydra's override parser, as Optuna distributions.

| override value                         | Optuna distribution                              |
|----------------------------------------|--------------------------------------------------|
| ``interval(a, b)``                     | ``FloatDistribution(a, b)``                      |
| ``tag(log, interval(a, b))``           | ``FloatDistribution(a, b, log=True)``            |
| ``tag(int, interval(a, b))``           | ``IntDistribution(a, b)`` (``log`` combines)     |
| ``range(a, b, s)``                     | ``IntDistribution(a, last, s)``, float if any    |
|                                        | bound is a float; ``last`` is the last value     |
|                                        | Hydra's range yields (``b`` is excluded)         |
| ``choice(x, y)``, ``x,y``, ``glob(*)`` | ``CategoricalDistribution([x, y])``              |
| anything else (``3``, ``[1,2]``)       | no distribution: the same override in every job  |
"""

from __future__ import annotations

from typing import Any

from hydra.core.override_parser.types import (
    ChoiceSweep,
    IntervalSweep,
    Override,
    QuotedString,
    RangeSweep,
    Transformer,
)
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)

TAGS = frozenset({"log", "int"})


def _fail(override: Override, why: str) -> ValueError:
    return ValueError(f"hydra.sweeper.params: {override.input_line!r}: {why}")


def _categorical(override: Override) -> CategoricalDistribution:
    value = override.value()
    if isinstance(value, ChoiceSweep):
        if value.tags:
            raise _fail(override, f"tags {sorted(value.tags)} do not apply to a choice")
        # Hydra's shuffle() would reorder the choices, and Optuna refuses a study whose
        # categorical choices change order between trials.
        if value.shuffle:
            raise _fail(override, "shuffle() has no meaning for Optuna")
        items: list[Any] = list(value.list)
    else:  # glob(...): the matching options of a config group
        items = list(override.sweep_iterator())
    choices = [x.text if isinstance(x, QuotedString) else x for x in items]
    for c in choices:
        if c is not None and not isinstance(c, bool | int | float | str):
            raise _fail(override, f"Optuna choices are scalars, got {c!r}")
    return CategoricalDistribution(choices)


def _range(override: Override, value: RangeSweep) -> BaseDistribution:
    if value.shuffle:
        raise _fail(override, "shuffle() has no meaning for Optuna")
    values = list(value.range())
    if not values:
        raise _fail(override, "the range is empty")
    low, high, step = min(values), max(values), abs(value.step)
    log = "log" in value.tags
    if log and step != 1:
        raise _fail(override, "tag(log, range(...)) needs a step of 1")
    if all(isinstance(v, int) for v in (value.start, value.stop, value.step)):
        return IntDistribution(int(low), int(high), log=log, step=int(step))
    return FloatDistribution(float(low), float(high), log=log, step=None if log else float(step))


def _interval(override: Override, value: IntervalSweep) -> BaseDistribution:
    assert value.start is not None and value.end is not None
    log = "log" in value.tags
    if "int" in value.tags:
        if not (float(value.start).is_integer() and float(value.end).is_integer()):
            raise _fail(override, "tag(int, interval(a, b)) needs integer bounds")
        return IntDistribution(int(value.start), int(value.end), log=log)
    return FloatDistribution(float(value.start), float(value.end), log=log)


def distribution(override: Override) -> BaseDistribution | None:
    """The Optuna distribution of a sweep override, or ``None`` for a plain value.

    Raises:
        ValueError: an unknown tag, a shuffled sweep, an empty range or non-scalar choices.
    """
    if not override.is_sweep_override():
        return None
    value = override.value()
    tags = set(getattr(value, "tags", ()))
    if tags - TAGS:
        raise _fail(override, f"unknown tags {sorted(tags - TAGS)}; known: {sorted(TAGS)}")
    if override.is_choice_sweep():
        return _categorical(override)
    if isinstance(value, RangeSweep):
        return _range(override, value)
    if isinstance(value, IntervalSweep):
        return _interval(override, value)
    raise _fail(override, f"unsupported sweep {override.value_type}")


def split(overrides: list[Override]) -> tuple[list[str], dict[str, BaseDistribution]]:
    """Split parsed overrides into fixed ones and the search space.

    A later override of the same key replaces an earlier one, so the command line (parsed after
    ``hydra.sweeper.params``) wins.

    Returns:
        The fixed overrides (``key=value`` strings, passed to every job) and the distributions
        by parameter name (the override's key, e.g. ``optim.alpha_scale``).
    """
    by_key: dict[tuple[str, str | None], tuple[Override, BaseDistribution | None]] = {}
    for o in overrides:
        by_key[(o.key_or_group, o.package)] = (o, distribution(o))
    fixed = [o.input_line or "" for o, d in by_key.values() if d is None]
    space = {o.get_key_element(): d for o, d in by_key.values() if d is not None}
    return fixed, space


def as_override(name: str, value: Any) -> str:
    """``name=value`` with the value written in Hydra's override grammar (strings escaped)."""
    return f"{name}={Transformer.str(value)}"
