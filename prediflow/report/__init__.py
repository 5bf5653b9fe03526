"""Tables and plots from finished run directories (``python -m prediflow.report <dir>``)."""

from prediflow.report.runs import (
    MetricsFileError,
    Run,
    RunGroup,
    Stat,
    group_runs,
    load_runs,
    run_name,
)
from prediflow.report.tables import (
    Omitted,
    Table,
    build_tables,
    to_csv,
    to_latex,
    to_markdown,
)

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
    "run_name",
    "to_csv",
    "to_latex",
    "to_markdown",
]
