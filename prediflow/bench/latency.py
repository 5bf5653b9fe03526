"""Latency, FLOPs and roofline ratio of the real pipeline, and a 60 Hz streaming histogram.

One configuration is a size (``conf/size/<size>.yaml``), N, M, a dtype, compile on/off and a
thread count. Its pipeline is built from the repository's configs as ``train.py`` would build it,
without data or training: untrained networks on the data's shapes (``hrc_sim`` by default: T_o =
30, T_p = 120, L = 20, J = 24, K = 8), every weight perturbed by a small seeded noise so that no
zero-initialised head makes a branch trivial. Latency does not depend on the weights' values.

A call is ``model.predict(human (1, T_o, J, 3), robot (1, T_o, K, 3), n, m, agg)``: one
observation to N coarse futures refined by N M residuals, through the input checks, the DCT, the
predictor, the refiner and the inverse DCT.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count

from prediflow.bench.machine import num_threads
from prediflow.metrics.timing import time_calls
from prediflow.pipeline import PrediFlow, StreamingPredictor

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


@dataclass(frozen=True)
class BenchConfig:
    """One benchmarked configuration.

    Attributes:
        size: ``conf/size`` preset (``tiny``, ``cpu``, ``paper``).
        n: N coarse predictions.
        m: M residuals each.
        dtype: ``"float32"`` or ``"bfloat16"`` (weights cast once, ``PrediFlow.to_inference``).
        compile: ``torch.compile`` of the networks (compiled during the warm-up).
        threads: intra-op threads (CPU), None for the current count.
        agg: ``"mean"`` or ``"all"``.
        refiner: ``conf/refiner`` name.
        shared: the refiner's per-coarse-prediction fast path (False: the original path).
        model: a trained model file to load instead of building ``size`` untrained.
    """

    size: str
    n: int
    m: int
    dtype: str = "float32"
    compile: bool = False
    threads: int | None = None
    agg: str = "mean"
    refiner: str = "flow"
    shared: bool = True
    model: str | None = None


def data_dims(data_cfg: Any) -> dict[str, Any]:
    """Shape facts of a data config (as :func:`prediflow.models.build.dims_of` of its module)."""
    fps = float(data_cfg.fps)
    return {
        "t_obs": int(round(float(data_cfg.obs_seconds) * fps)),
        "t_pred": int(round(float(data_cfg.pred_seconds) * fps)),
        "n_dct": int(data_cfg.n_dct),
        "n_joints": int(data_cfg.n_joints),
        "n_keypoints": None if data_cfg.n_keypoints is None else int(data_cfg.n_keypoints),
        "fps": fps,
    }


def compose_run_config(overrides: list[str]) -> Any:
    """Compose ``conf/train.yaml`` with ``overrides`` (Hydra's compose API, no app, no run)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from prediflow.data.catalog import conf_dir

    if GlobalHydra.instance().is_initialized():
        return compose("train", overrides=overrides)
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose("train", overrides=overrides)


def build_pipeline(
    size: str,
    refiner: str = "flow",
    predictor: str = "swiftdiff",
    data: str = "hrc_sim",
    robot_cond: bool = True,
    perturb: float = 0.02,
    seed: int = 0,
) -> PrediFlow:
    """An untrained pipeline built from the configs, in eval mode, float32, on the CPU.

    Args:
        size, refiner, predictor, data: config names (``conf/<group>/<name>.yaml``); the
            recipe of the same name as ``size`` goes with it (``conf/recipe/<size>.yaml``).
        robot_cond: condition the refiner on the robot.
        perturb: std of the seeded noise added to every weight (0: the initialisation).
        seed: seed of the initialisation and the perturbation.

    Returns:
        The pipeline; the refiner's alpha is 1.
    """
    from prediflow.models.build import build_predictor_net, build_refiner_net
    from prediflow.models.predictors.base import FrozenPredictor

    cfg = compose_run_config(
        [
            f"size={size}",
            f"recipe={size}",
            f"refiner={refiner}",
            f"predictor={predictor}",
            f"data={data}",
        ]
        + [f"robot_cond={str(robot_cond).lower()}"]
    )
    dims = data_dims(cfg.data)
    torch.manual_seed(seed)
    pred = build_predictor_net(cfg.predictor, dims)
    ref = build_refiner_net(cfg.refiner, dims, robot_cond)
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for module in (pred, ref):
            for p in [] if module is None else module.parameters():
                p.add_(perturb * torch.randn(p.shape, generator=g, dtype=p.dtype))
    if ref is not None:
        ref.set_alpha(1.0)
    model = PrediFlow(
        FrozenPredictor(pred),
        ref,
        dims["t_obs"],
        dims["t_pred"],
        dims["n_dct"],
        robot_cond=robot_cond,
    )
    return model.eval()


def observation(model: PrediFlow, seed: int = 0) -> tuple[Tensor, Tensor | None]:
    """One plausible observation: a random-walk human (1, T_o, J, 3) and robot (1, T_o, K, 3)."""
    g = torch.Generator().manual_seed(seed)

    def walk(points: int) -> Tensor:
        start = torch.rand(1, 1, points, 3, generator=g)  # metres
        steps = 0.005 * torch.randn(1, model.t_obs, points, 3, generator=g)
        return start + steps.cumsum(dim=1)  # (1, T_o, P, 3)

    robot = walk(model.n_keypoints) if model.needs_robot else None
    return walk(model.n_joints), robot


def count_flops(fn: Callable[[], object]) -> int:
    """FLOPs of one call of ``fn`` (``FlopCounterMode``: matmuls, convolutions, attention).

    The CPU's fused attention kernel has no formula in torch's counter; it is counted with the
    counter's own attention formula (``4 B H T^2 d`` for the two products).
    """
    cpu_sdpa = torch.ops.aten._scaled_dot_product_flash_attention_for_cpu

    def sdpa_cpu(q: Any, k: Any, v: Any, *_: Any, **__: Any) -> int:
        return sdpa_flop_count(q, k, v)

    counter = FlopCounterMode(display=False, custom_mapping={cpu_sdpa: sdpa_cpu})
    with counter, torch.inference_mode():
        fn()
    return int(counter.get_total_flops())


def summarize(times_s: list[float]) -> dict[str, float]:
    """p50, p90, mean, min and max of a list of seconds, in milliseconds."""
    ms = np.asarray(times_s) * 1e3
    return {
        "p50_ms": float(np.percentile(ms, 50)),
        "p90_ms": float(np.percentile(ms, 90)),
        "mean_ms": float(ms.mean()),
        "min_ms": float(ms.min()),
        "max_ms": float(ms.max()),
    }


def parity(got: Tensor, want: Tensor) -> dict[str, float | None]:
    """How far a cast/compiled pipeline's (B, S, T_p, J, 3) output is from float32 eager's.

    Returns:
        ``max_abs_m`` and ``mean_abs_m`` (metres) and ``mean_over_spread``, the mean absolute
        difference over the mean std of the S samples (None for S = 1).
    """
    diff = (got.float() - want).abs()
    spread = want.std(dim=1).mean() if want.shape[1] > 1 else None
    return {
        "max_abs_m": float(diff.max()),
        "mean_abs_m": float(diff.mean()),
        "mean_over_spread": None if spread is None else float(diff.mean() / spread),
    }


def _parts(model: PrediFlow) -> dict[str, int]:
    """Parameter counts of the predictor and the refiner."""
    count = lambda mod: 0 if mod is None else sum(p.numel() for p in mod.parameters())  # noqa: E731
    return {"predictor": count(model.predictor), "refiner": count(model.refiner)}


def _dtypes(model: PrediFlow) -> dict[str, str | None]:
    """The compute dtype of each heavy network (``PrediFlow.networks``), None where absent."""
    return {
        part: None if net is None else str(next(net.parameters()).dtype).removeprefix("torch.")
        for part, net in model.networks().items()
    }


def bench_config(
    cfg: BenchConfig,
    peaks: dict[tuple[str, int | None], float],
    device: torch.device,
    calls: int = 20,
    warmup: int = 3,
) -> dict[str, Any]:
    """Latency, FLOPs and roofline ratio of one configuration.

    The FLOPs are counted on one float32 eager call (the same arithmetic as the timed calls,
    whatever their dtype or compilation), which also gives the reference of :func:`parity`; the
    pipeline is then cast/compiled, warmed up, compared with the reference (same seed) and
    timed.

    Args:
        cfg: the configuration.
        peaks: measured GEMM peak in GF/s by ``(dtype, threads)`` (threads None on a GPU).
        device: where to run.
        calls: timed calls (>= 1; the CLI asks for >= 20).
        warmup: untimed calls first (>= 1; the first one compiles when ``cfg.compile``).

    Returns:
        JSON-ready dict: the configuration, ``latency`` (:func:`summarize`), ``flops``,
        ``achieved_gflops`` (FLOPs / p50), ``peak_gflops``, ``peak_ratio``, ``warmup_s``
        (each warm-up call), ``fits_60hz`` (p50 <= 1/60 s), ``params`` and ``dtypes`` (the
        compute dtype of each network), ``parity`` (:func:`parity` against float32 eager).
    """
    on_cpu = device.type == "cpu"
    with num_threads(cfg.threads if on_cpu else None) as threads:
        if cfg.model is not None:
            from prediflow.pipeline import load_pipeline

            model = load_pipeline(cfg.model, map_location=device)
        else:
            model = build_pipeline(cfg.size, cfg.refiner).to(device)
        if hasattr(model.refiner, "share_conditions"):
            model.refiner.share_conditions = cfg.shared
        human, robot = (None if x is None else x.to(device) for x in observation(model))

        def call(seed: int | None = None) -> Tensor:
            gen = None if seed is None else torch.Generator(device=device).manual_seed(seed)
            return model.predict(human, robot, n=cfg.n, m=cfg.m, agg=cfg.agg, generator=gen)

        flops = count_flops(call)
        want = call(seed=0)
        model.to_inference(dtype=DTYPES[cfg.dtype], compile=cfg.compile)
        warm = time_calls(call, max(1, warmup), device)
        close = parity(call(seed=0), want)
        times = time_calls(call, calls, device)
    lat = summarize(times)
    threads = threads if on_cpu else None
    peak = peaks.get((cfg.dtype, threads))
    achieved = flops / (lat["p50_ms"] / 1e3) / 1e9
    return {
        **asdict(cfg),
        "threads": threads,
        "calls": calls,
        "warmup_s": warm,
        "latency": lat,
        "flops": flops,
        "achieved_gflops": achieved,
        "peak_gflops": peak,
        "peak_ratio": None if not peak else achieved / peak,
        "fits_60hz": lat["p50_ms"] <= 1e3 / 60.0,
        "params": _parts(model),
        "dtypes": _dtypes(model),
        "parity": close,
    }


#: Histogram bin edges (ms) of the streaming latencies; the last bin is open-ended.
STREAM_EDGES_MS = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 1e3 / 60.0, 20.0, 25.0, 1e3 / 30.0)


def stream_latency(
    model: PrediFlow,
    n: int,
    m: int,
    agg: str = "mean",
    frames: int = 120,
    fps: float = 60.0,
    warmup: int = 3,
    wait: str = "sleep",
) -> dict[str, Any]:
    """Per-frame latency of :class:`StreamingPredictor` fed at ``fps`` in real time.

    T_o frames are buffered first, then ``warmup`` untimed predicting pushes, then ``frames``
    pushes, each at its tick ``start + i / fps`` (or at once when the previous push ran past
    it). Every push predicts. Between pushes the loop sleeps (``wait="sleep"``, what a
    deployment's frame loop usually does: on a loaded machine other processes take the core and
    its caches meanwhile, so a push can take longer than back-to-back ``predict`` calls) or
    spins on the clock (``"spin"``, which keeps the core).

    Args:
        model: the pipeline (already cast/compiled as wanted).
        n, m, agg: the stream's sampling settings.
        frames: timed pushes.
        fps: the frame rate; the budget of one push is ``1 / fps``.
        warmup: untimed predicting pushes before the timed ones.
        wait: ``"sleep"`` or ``"spin"`` until the next tick.

    Returns:
        JSON-ready dict: settings, :func:`summarize` of the push latencies, ``over_budget``
        (share of pushes longer than ``1 / fps``), ``late`` (share whose result came after the
        next frame's tick) and ``histogram`` (``edges_ms`` and ``counts``, the last bin open).
    """
    if wait not in ("sleep", "spin"):
        raise ValueError(f"wait must be 'sleep' or 'spin', got {wait!r}")
    stream = StreamingPredictor(model, n=n, m=m, agg=agg)
    human, robot = observation(model)
    human, robot = human[0], None if robot is None else robot[0]  # (T_o, J, 3), (T_o, K, 3)
    for i in range(model.t_obs):
        stream.push(human[i], None if robot is None else robot[i], predict=False)
    last_h, last_r = human[-1], None if robot is None else robot[-1]
    for _ in range(warmup):
        stream.push(last_h, last_r)
    period = 1.0 / fps
    lat, late = [], 0
    start = time.perf_counter()
    for i in range(frames):
        tick = start + i * period
        now = time.perf_counter()
        if wait == "sleep" and now < tick:
            time.sleep(tick - now)
        while time.perf_counter() < tick:  # spin (after a sleep: its last microseconds)
            pass
        begin = time.perf_counter()
        stream.push(last_h, last_r)
        if model.dct.device.type == "cuda":  # kernels are asynchronous
            torch.cuda.synchronize(model.dct.device)
        end = time.perf_counter()
        lat.append(end - begin)
        late += end > tick + period
    ms = np.asarray(lat) * 1e3
    edges = np.asarray(STREAM_EDGES_MS)
    counts = np.bincount(np.searchsorted(edges, ms, side="right") - 1, minlength=len(edges))
    return {
        "n": n,
        "m": m,
        "agg": agg,
        "fps": fps,
        "wait": wait,
        "budget_ms": period * 1e3,
        "frames": frames,
        "latency": summarize(lat),
        "over_budget": float((ms > period * 1e3).mean()),
        "late": late / frames,
        "histogram": {"edges_ms": list(STREAM_EDGES_MS), "counts": counts.tolist()},
    }
