"""Wall-clock inference timing with warm-up and CUDA synchronisation.

No reference timing script exists (docs/design.md §11), so the protocol is fixed here: ``n_warmup``
untimed calls, then ``n_runs`` calls each timed with ``time.perf_counter`` between two
``torch.cuda.synchronize()`` calls on CUDA (kernels are asynchronous, so without them the
launch time would be measured), all under ``torch.inference_mode()``. The report names the
device: the GPU model, or the CPU model and the intra-op thread count.
"""

from __future__ import annotations

import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch


def _cpu_model() -> str:
    """CPU model name from /proc/cpuinfo, falling back to ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def device_name(device: torch.device) -> str:
    """Describe a device for a timing report.

    Args:
        device: the device the timed function runs on.

    Returns:
        E.g. ``"NVIDIA H100 80GB HBM3 (cuda:0)"`` or ``"AMD EPYC 7B13 (cpu, 4 threads)"``.
    """
    device = torch.device(device)
    if device.type == "cuda":
        index = device.index if device.index is not None else torch.cuda.current_device()
        return f"{torch.cuda.get_device_name(index)} (cuda:{index})"
    if device.type == "cpu":
        return f"{_cpu_model()} (cpu, {torch.get_num_threads()} threads)"
    return str(device)


def time_calls(fn: Callable[[], object], calls: int, device: torch.device) -> list[float]:
    """Wall seconds of ``calls`` calls of ``fn`` (CUDA synchronised around each)."""
    device = torch.device(device)

    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    times = []
    for _ in range(calls):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - start)
    return times


def time_inference(
    fn: Callable[[], object], device: torch.device, n_warmup: int = 5, n_runs: int = 20
) -> dict[str, float | int | str]:
    """Time a zero-argument inference function.

    Args:
        fn: the call to time, e.g. ``lambda: model.refine(y_init, cond_h, cond_r, m, agg)``.
        device: the device ``fn`` runs on; CUDA devices are synchronised around every run.
        n_warmup: untimed calls before timing (>= 0).
        n_runs: timed calls (>= 1).

    Returns:
        Dict with ``mean_s``, ``std_s`` (sample standard deviation, 0 for one run),
        ``median_s``, ``min_s``, ``n_runs``, ``n_warmup`` and ``device`` (a readable name).

    Raises:
        ValueError: if ``n_runs < 1`` or ``n_warmup < 0``.
    """
    if n_runs < 1 or n_warmup < 0:
        raise ValueError(f"need n_runs >= 1 and n_warmup >= 0, got {n_runs} and {n_warmup}")
    device = torch.device(device)
    with torch.inference_mode():
        for _ in range(n_warmup):
            fn()
        times = time_calls(fn, n_runs, device)
    return {
        "mean_s": statistics.fmean(times),
        "std_s": statistics.stdev(times) if len(times) > 1 else 0.0,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "n_runs": n_runs,
        "n_warmup": n_warmup,
        "device": device_name(device),
    }
