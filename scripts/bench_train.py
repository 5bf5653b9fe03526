"""Training throughput on this machine: optimiser steps per second of each model's training step.

Measures, in one process and interleaved (so the machine's load hits every variant alike), one
full optimiser step (forward, backward, AdamW, EMA) of the refiner and of the predictors at the
``size=cpu`` shapes of hrc_sim (B = 256, T = 150, J = 24, K = 8, L = 20), for the variants the
CPU recipe can choose from:

- ``base``: the recipe before this benchmark (AdamW per-tensor loop, per-tensor EMA);
- ``foreach``: AdamW ``foreach=True`` and a multi-tensor EMA (``ema_update``);
- ``fused``: AdamW ``fused=True`` and the multi-tensor EMA;
- ``bf16``: ``foreach`` under ``torch.autocast("cpu", torch.bfloat16)``;
- ``no_coarse`` (refiner): the coarse prediction drawn once instead of every step, i.e. the share
  of a step spent in the frozen predictor;
- ``bank`` (``distill``: SwiftDiff distilled from a 20-step TransFusion): the student trains on a
  teacher-target bank built once, instead of running the teacher's sampler in every step.

Threads: every variant at 1 and 2 torch threads. Prints the machine, the load and a table of
steps/s and ratios to ``base`` at the same thread count.

    python scripts/bench_train.py [--steps 20] [--models refiner,transfusion,swiftdiff,distill]
        [--variants foreach,no_coarse]   # base is always timed, as the ratios' reference
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import time
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from prediflow.metrics.timing import device_name
from prediflow.models.registry import build_net
from prediflow.optim import ema_update

SHAPES = {"t_obs": 30, "t_pred": 120, "n_dct": 20, "n_joints": 24, "n_keypoints": 8}
BATCH = 256

NETS: dict[str, dict[str, Any]] = {
    "refiner": {
        "_target_": "prediflow.models.refiners.flow.FlowRefiner",
        "latent": 128,
        "depth": 3,
        "n_heads": 4,
        "ff_dim": 256,
        "dropout": 0.0,
        "grid_frac": 0.5,
    },
    "transfusion": {
        "_target_": "prediflow.models.predictors.transfusion.TransFusion",
        "latent": 128,
        "depth": 3,
        "ff_dim": 256,
        "ddim_steps": 20,
        "data_scale": 0.1,
    },
    "swiftdiff": {
        "_target_": "prediflow.models.predictors.swiftdiff.SwiftDiff",
        "latent": 128,
        "depth": 3,
        "data_scale": 0.1,
    },
}


def per_tensor_ema(ema: nn.Module, model: nn.Module, decay: float) -> None:
    """The EMA as it was before the multi-tensor version (one lerp per parameter)."""
    with torch.no_grad():
        for e, p in zip(ema.parameters(), model.parameters(), strict=True):
            e.lerp_(p, 1.0 - decay)


def make_step(model_name: str, variant: str) -> Callable[[], None]:
    """One training step closure for ``model_name`` under ``variant`` (state kept inside)."""
    torch.manual_seed(0)
    s = SHAPES
    dim, L = 3 * s["n_joints"], s["n_dct"]
    y = torch.randn(BATCH, L, dim)
    cond_h = torch.randn(BATCH, L, dim)
    if model_name == "refiner":
        net = build_net(
            "refiner", NETS["refiner"], n_dct=L, dim=dim, robot_dim=3 * s["n_keypoints"]
        )
        net.set_alpha(1.0)
        predictor = build_net(
            "predictor",
            NETS["swiftdiff"],
            t_obs=s["t_obs"],
            t_pred=s["t_pred"],
            n_joints=s["n_joints"],
            n_dct=L,
        ).eval()
        cond_r = torch.randn(BATCH, L, 3 * s["n_keypoints"])
        fixed = predictor.sample(cond_h, 1)[:, 0].detach()

        def loss_fn() -> torch.Tensor:
            if variant == "no_coarse":
                coarse = fixed
            else:
                with torch.no_grad():
                    coarse = predictor.sample(cond_h, 1)[:, 0]
            return net.loss(y, coarse, cond_h, cond_r)

    elif model_name == "distill":
        from prediflow.models.predictors.distill import Distiller, build_target_bank

        shape_kw = {
            "t_obs": s["t_obs"],
            "t_pred": s["t_pred"],
            "n_joints": s["n_joints"],
            "n_dct": L,
        }
        teacher = build_net("predictor", NETS["transfusion"], **shape_kw).eval()
        net = build_net("predictor", NETS["swiftdiff"], **shape_kw)
        trainee = Distiller(net, teacher, stage="one_step_teacher")
        x_full = torch.randn(BATCH, s["t_obs"] + s["t_pred"], dim)
        if variant == "bank":  # built once, outside the timed steps (its cost is printed)
            start = time.perf_counter()
            bank = build_target_bank(net, teacher, "one_step_teacher", [x_full] * 4, 4 * BATCH)
            print(f"  target bank of {len(bank)} windows: {time.perf_counter() - start:.1f} s")
            trainee.use_bank(bank)

        def loss_fn() -> torch.Tensor:
            return trainee.loss(x_full)

    else:
        net = build_net(
            "predictor",
            NETS[model_name],
            t_obs=s["t_obs"],
            t_pred=s["t_pred"],
            n_joints=s["n_joints"],
            n_dct=L,
        )
        x_full = torch.randn(BATCH, s["t_obs"] + s["t_pred"], dim)

        def loss_fn() -> torch.Tensor:
            return net.loss(x_full)

    net.train()
    params = [p for p in net.parameters() if p.requires_grad]
    kwargs: dict[str, Any] = {"lr": 1e-3}
    if variant in ("foreach", "bf16", "no_coarse"):
        kwargs["foreach"] = True
    elif variant == "fused":
        kwargs["fused"] = True
    opt = torch.optim.AdamW(params, **kwargs)
    ema = copy.deepcopy(net).requires_grad_(False)
    update = per_tensor_ema if variant == "base" else ema_update

    def step() -> None:
        with torch.autocast("cpu", torch.bfloat16, enabled=variant == "bf16"):
            loss = loss_fn()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        update(ema, net, 0.99)

    return step


VARIANTS = {
    "refiner": ("base", "foreach", "fused", "bf16", "no_coarse"),
    "transfusion": ("base", "foreach", "fused", "bf16"),
    "swiftdiff": ("base", "foreach", "fused", "bf16"),
    # SwiftDiff distilled from a 20-step TransFusion: the teacher's sampler inside every step
    # (base) against a teacher-target bank built once (bank).
    "distill": ("base", "bank"),
}


def measure(steps: dict[str, Callable[[], None]], n: int, rounds: int) -> dict[str, float]:
    """Median over ``rounds`` interleaved rounds of ``n`` steps each; steps per second."""
    for fn in steps.values():  # warm-up
        fn()
        fn()
    rates: dict[str, list[float]] = {k: [] for k in steps}
    for _ in range(rounds):
        for name, fn in steps.items():
            start = time.perf_counter()
            for _ in range(n):
                fn()
            rates[name].append(n / (time.perf_counter() - start))
    return {k: sorted(v)[len(v) // 2] for k, v in rates.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10, help="steps per variant per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--models", default="refiner,transfusion,swiftdiff,distill")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument(
        "--variants", default=None, help="only these, e.g. foreach,no_coarse (default: all)"
    )
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args()
    known = {v for names in VARIANTS.values() for v in names}
    if args.variants and (unknown := set(args.variants.split(",")) - known):
        ap.error(f"unknown --variants {sorted(unknown)}; known: {sorted(known)}")
    load = os.getloadavg()
    print(f"machine: {device_name(torch.device('cpu'))}; torch {torch.__version__}")
    print(f"load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} ({os.cpu_count()} cores)")
    print(f"batch {BATCH}, shapes {SHAPES}, {args.rounds} rounds x {args.steps} steps, median")
    results: dict[str, Any] = {"machine": device_name(torch.device("cpu")), "load": load}
    for model in args.models.split(","):
        for threads in (int(t) for t in args.threads.split(",")):
            torch.set_num_threads(threads)
            wanted = args.variants.split(",") if args.variants else VARIANTS[model]
            names = ["base"] + [v for v in VARIANTS[model] if v in wanted and v != "base"]
            steps = {v: make_step(model, v) for v in names}
            rates = measure(steps, args.steps, args.rounds)
            base = rates["base"]
            row = "  ".join(f"{v} {r:6.2f}/s ({r / base:4.2f}x)" for v, r in rates.items())
            print(f"{model:12s} {threads} thr  {row}")
            results[f"{model}@{threads}"] = rates
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
