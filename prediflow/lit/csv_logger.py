"""A CSV logger whose learning curve survives a resumed run.

Lightning's ``CSVLogger`` deletes an existing ``metrics.csv`` when its writer is created, so a run
resumed from ``last.ckpt`` (``resume=auto``) lost every row logged before the interruption: the
learning curve of a resumed predictor started at the epoch it resumed from. This logger reads
the earlier rows before the writer deletes them and puts them back, with their header, so the
rows of the resumed attempt are appended to them.

Rows the interrupted attempt logged after its last checkpoint are kept as well, so a few steps
may appear twice; the later row of a step is the resumed attempt's.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from lightning.pytorch.loggers import CSVLogger


class ResumableCSVLogger(CSVLogger):
    """:class:`lightning.pytorch.loggers.CSVLogger` that keeps an earlier ``metrics.csv``."""

    @property
    def experiment(self) -> Any:
        if self._experiment is not None:
            return self._experiment
        path = Path(self.log_dir) / "metrics.csv"
        old = path.read_text() if path.is_file() else ""
        writer = super().experiment  # deletes metrics.csv
        header = next(csv.reader([old.splitlines()[0]]), []) if old.strip() else []
        if header:
            path.write_text(old)
            # The writer appends when the file exists and rewrites it only for keys it has not
            # seen: seed it with the old header so earlier columns are kept.
            writer.metrics_keys = sorted(set(header))
        return writer
