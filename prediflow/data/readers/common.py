"""Helpers shared by the readers: split labels, the natural file order and error text."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def why(err: BaseException) -> str:
    """``"<ExceptionType>: <message>"``, shortened, for wrapping low-level errors."""
    text = f"{type(err).__name__}: {err}"
    return text if len(text) <= 300 else text[:297] + "..."


def split_labels(n: int, fractions: Sequence[float], rng: np.random.Generator) -> list[str]:
    """Assign ``n`` items to train/val/test by a seeded permutation and cumulative fractions."""
    order = rng.permutation(n)
    # half-up rounding of the cumulative boundaries (Python's round() would round half to even)
    b1 = int(math.floor(fractions[0] * n + 0.5 + 1e-9))
    b2 = int(math.floor((fractions[0] + fractions[1]) * n + 0.5 + 1e-9))
    labels = [""] * n
    for rank, i in enumerate(order):
        labels[i] = "train" if rank < b1 else ("val" if rank < b2 else "test")
    return labels


def natural_key(p: Path) -> tuple:
    """Sort key of a file by its stem, numbers compared as numbers (``x_2`` before ``x_10``)."""
    return tuple(int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.stem))
