"""Framework-free flow-matching core: probability path, loss, residual scaling and ODE solver."""

from prediflow.flow.path import (
    PathSample,
    estimate_alpha,
    flow_matching_loss,
    sample_path,
    sample_times,
)
from prediflow.flow.solver import integrate, solver_times

__all__ = [
    "PathSample",
    "estimate_alpha",
    "flow_matching_loss",
    "integrate",
    "sample_path",
    "sample_times",
    "solver_times",
]
