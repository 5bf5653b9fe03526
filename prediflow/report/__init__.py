"""Tables and plots from finished run directories (``python -m prediflow.report <dir>``)."""

from prediflow.report.cells import Omitted, Table
from prediflow.report.render import to_csv, to_latex, to_markdown
from prediflow.report.runs import (
    Run,
    RunGroup,
    Stat,
    group_runs,
    load_runs,
    run_name,
)
from prediflow.report.schema import MetricsFileError, read_metrics, write_metrics
from prediflow.report.tables import build_tables

__all__ = [
    "MetricsFileError",
    "Omitted",
    "Run",
    "RunGroup",
    "Stat",
    "Table",
    "build_tables",
    "group_runs",
    "load_runs",
    "read_metrics",
    "run_name",
    "to_csv",
    "to_latex",
    "to_markdown",
    "write_metrics",
]
