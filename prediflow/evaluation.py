"""Full evaluation of a :class:`~prediflow.pipeline.PrediFlow` on a split, plus honest baselines.

For every window of the split it draws N coarse predictions and refines them (M residuals each),
then scores with :class:`~prediflow.metrics.accumulator.MotionMetrics`:

- ``model``: the refined samples (S = N or N·M);
- ``predictor``: the raw N coarse samples (the predictor alone);
- ``sample_mean``: the mean of the N coarse samples used as one prediction;
- ``last_frame``: the constant-pose baseline, the last observed frame held for the whole future
  (exact, in the time domain);
- ``shrink@λ``: the coarse samples shrunk toward their mean, ``x̄ + λ (x − x̄)``, for each λ of a
  grid; the caller tunes λ on the validation split (averaging residuals contracts samples too,
  so a refiner's gain on median/worst errors must be shown beyond what shrinkage buys);
- ``knn`` (when a :class:`~prediflow.knn.KNNReference` is given): the futures of the N training
  windows whose observed human motion is nearest, as N samples
  (:func:`~prediflow.knn.knn_samples`), a non-parametric reference of what the data allow;
- ``knn_mean``: the mean of those N samples used as one prediction.

Every entry carries the same metric keys: the whole-pose ADE / FDE (``ade_*``, ``fde_*``: L2
norm of the flattened 3J pose, the paper's convention) and next to them the per-joint MPJPE
(``mpjpe_best / _median / _worst``, metres; :mod:`prediflow.metrics.displacement` states both
conventions and the sample rule). Calibration too is scored for the model and for each
baseline alike: the energy score (``energy_score``) of the sample set, and, for S >= 2 samples,
the coverage of the truth by the samples' central 50 % ball at each horizon (``coverage``,
``coverage_<h>s``) and the truth's rank histogram (``rank_hist_<j>``;
:mod:`prediflow.metrics.calibration`). ``predictor`` thus gives the predictor-alone numbers to
compare a refiner's calibration with.

Also reported: the residual spread of a stochastic refiner (std over its M residuals relative to
the norm of their mean) and inference time (1 observation -> N predictions, warm-up, mean of runs).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from prediflow.data.multimodal import gather_multimodal_gt
from prediflow.knn import KNNReference, knn_samples
from prediflow.metrics.accumulator import MotionMetrics
from prediflow.metrics.timing import time_inference
from prediflow.pipeline import PrediFlow

log = logging.getLogger(__name__)


def _metrics(
    dm: Any,
    fps: float,
    horizons: Sequence[float],
    radius: float,
    links: Any,
    coverage_level: float = 0.5,
    rank_bins: int = 10,
) -> MotionMetrics:
    return MotionMetrics(
        fps=fps,
        horizons_s=tuple(horizons),
        robot_links=links,
        penetration_radius=radius,
        group_names=list(dm.event_names) if dm.event_names is not None else None,
        coverage_level=coverage_level,
        rank_bins=rank_bins,
    )


def _floats(d: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in d.items()}


def _spread_sums(
    model: PrediFlow,
    y_init: torch.Tensor,
    obs_h: torch.Tensor,
    obs_r: torch.Tensor | None,
    m: int,
    generator: torch.Generator,
) -> tuple[float, float]:
    """Sums of the residual spread's numerator and denominator over B windows' N samples.

    Args:
        y_init: (B, N, L, D) coarse samples (DCT); obs_h: (B, T_o, J, 3); obs_r: (B, T_o, K, 3).

    Returns:
        ``(sum of ||res - mean_M res||_rms over M, sum of ||mean_M res||)``, one term per
        (window, coarse sample); the spread is their ratio.
    """
    cond_h, cond_r = model.conditions(obs_h, obs_r)
    res = model.refiner.refine_residuals(y_init, cond_h, cond_r, m=m, generator=generator)
    centre = res.mean(dim=2, keepdim=True)  # (B, N, 1, L, D) of res (B, N, M, L, D)
    num = (res - centre).pow(2).sum(dim=(-2, -1)).mean(dim=2).sqrt().sum().item()
    return num, centre.pow(2).sum(dim=(-2, -1)).sqrt().sum().item()


@torch.inference_mode()
def evaluate_split(
    model: PrediFlow,
    dm: Any,
    split: str,
    n: int,
    m: int,
    agg: str,
    horizons: Sequence[float] = (0.5, 1.0, 1.5, 2.0),
    penetration_radius: float = 0.05,
    robot_links: list[tuple[int, int]] | None = None,
    shrink_grid: Sequence[float] = (),
    knn: KNNReference | None = None,
    seed: int = 0,
    batch_size: int = 8,
    progress: bool = True,
    coverage_level: float = 0.5,
    rank_bins: int = 10,
    on_batch: Callable[[int, int], None] | None = None,
    spread_windows: int = 64,
) -> dict[str, dict[str, float]]:
    """Score the model and the baselines on every (kept) window of ``split``.

    Args:
        model: the pipeline (eval mode is set here).
        dm: a set-up :class:`~prediflow.data.datamodule.HRCDataModule`.
        split: ``val`` or ``test``.
        n, m, agg: N coarse predictions, M residuals, aggregation.
        robot_links: robot link segments for the penetration rate (``None``: not computed).
        shrink_grid: shrinkage factors λ to score.
        knn: a fitted nearest-neighbour reference (fit it once per data module, on its train
            split); scores ``knn`` (N neighbours' futures) and ``knn_mean``. ``None``: skipped.
        seed: seed of the sampling noise (the same for every run, so runs are comparable).
        batch_size: windows per forward pass. The predictor's and the refiner's noise come
            from one generator, batch after batch, so another batch size draws other noise
            (the numbers change as with another seed). On a CPU 8 is as fast as larger
            batches; a GPU wants more.
        progress: show a progress bar.
        coverage_level: central share of the samples tested by the ``coverage*`` keys.
        rank_bins: bins of the truth's rank histogram (``rank_hist_<j>`` keys).
        on_batch: optional ``(windows done, total)`` callback after every batch (a heartbeat).
        spread_windows: the residual spread is measured on the first ``spread_windows``
            windows (it needs a second refiner pass, with its own noise; 64 = the first 8
            batches of 8, as before the batch size was a parameter).

    Returns:
        ``{"model": {...}, "predictor": {...}, "sample_mean": {...}, "shrink@λ": {...}, ...}``
        (``"knn"`` and ``"knn_mean"`` with ``knn``).
    """
    model.eval()
    device = next(model.parameters()).device
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    ds = dm.eval_dataset(split)
    mm_index = dm.multimodal(split)
    futures = dm.future(split)  # (W, T_p, J, 3)
    groups = dm.groups(split)
    fps, t_obs = dm.fps, dm.spec.t_obs
    use_robot = robot_links is not None and ds.with_robot
    names = [
        "model",
        "predictor",
        "sample_mean",
        "last_frame",
        *[f"shrink@{lam:g}" for lam in shrink_grid],
        *(["knn", "knn_mean"] if knn is not None else []),
    ]
    if model.refiner is None:
        names.remove("model")
    meters = {
        k: _metrics(
            dm,
            fps,
            horizons,
            penetration_radius,
            robot_links if use_robot else None,
            coverage_level,
            rank_bins,
        )
        for k in names
    }
    gen = torch.Generator(device=device).manual_seed(seed)
    spread_num, spread_den = 0.0, 0.0
    columns = (
        TextColumn(f"eval {split}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, disable=not progress, transient=True) as bar:
        task = bar.add_task(split, total=len(ds))
        for lo in range(0, len(ds), batch_size):
            idx = list(range(lo, min(lo + batch_size, len(ds))))
            items = [ds[i] for i in idx]
            human = torch.stack([it["human"] for it in items]).to(device)  # (B, T, J, 3)
            robot = (
                torch.stack([it["robot"] for it in items]).to(device) if ds.with_robot else None
            )
            J = human.shape[2]
            gt = human[:, t_obs:]  # (B, T_p, J, 3)
            mm_gt = [g.to(device) for g in gather_multimodal_gt(mm_index, futures, idx)]
            rob_fut = robot[:, t_obs:] if use_robot else None
            grp = None if groups is None else [groups[i] for i in idx]
            # Only the observed frames condition the model (it reads the most recent T_o).
            obs_h = human[:, :t_obs]
            obs_r = None if robot is None else robot[:, :t_obs]
            y_init, y = model.sample_dct(obs_h, obs_r, n, m, agg, generator=gen)
            x_init = model.decode_future(y_init, J)  # (B, N, T_p, J, 3)
            upd = {"gt": gt, "mm_gt": mm_gt, "robot_future": rob_fut, "groups": grp}
            if model.refiner is not None:
                meters["model"].update(model.decode_future(y, J), **upd)
            meters["predictor"].update(x_init, **upd)
            mean = x_init.mean(dim=1, keepdim=True)  # (B, 1, T_p, J, 3)
            meters["sample_mean"].update(mean, **upd)
            held = human[:, t_obs - 1 : t_obs].expand_as(gt)[:, None]  # (B, 1, T_p, J, 3)
            meters["last_frame"].update(held, **upd)
            for lam in shrink_grid:
                meters[f"shrink@{lam:g}"].update(mean + lam * (x_init - mean), **upd)
            if knn is not None:
                x_knn = knn_samples(knn, obs_h, n)  # (B, N, T_p, J, 3)
                meters["knn"].update(x_knn, **upd)
                meters["knn_mean"].update(x_knn.mean(dim=1, keepdim=True), **upd)
            k = min(len(idx), spread_windows - lo)  # windows of this batch in the spread
            if k > 0 and m > 1 and hasattr(model.refiner, "refine_residuals"):
                obs_r_k = None if obs_r is None else obs_r[:k]
                num, den = _spread_sums(model, y_init[:k], obs_h[:k], obs_r_k, m, gen)
                spread_num, spread_den = spread_num + num, spread_den + den
            bar.advance(task, len(idx))
            if on_batch is not None:
                on_batch(idx[-1] + 1, len(ds))
    out = {k: _floats(v.compute()) for k, v in meters.items()}
    if spread_den > 0 and "model" in out:
        out["model"]["residual_spread"] = spread_num / spread_den
    return out


def choose_shrink(val: dict[str, dict[str, float]], key: str = "ade_median") -> float:
    """The shrinkage factor λ with the lowest ``key`` on the validation results."""
    cands = {float(k.split("@", 1)[1]): v[key] for k, v in val.items() if k.startswith("shrink@")}
    if not cands:
        raise ValueError("no shrink@λ results to choose from")
    return min(cands, key=cands.get)


@torch.inference_mode()
def time_pipeline(
    model: PrediFlow,
    human: torch.Tensor,
    robot: torch.Tensor | None,
    n: int,
    m: int,
    agg: str,
    n_warmup: int = 5,
    n_runs: int = 20,
) -> dict[str, Any]:
    """Inference time of predictor, refiner and both for 1 observation -> N predictions.

    Args:
        human: (1, T_o, J, 3) one observation; robot: (1, T_o, K, 3) or ``None``.

    Returns:
        ``{"predictor_s", "refiner_s" (if any), "total_s", "device", ...}`` in seconds (means).
    """
    model.eval()
    device = next(model.parameters()).device
    human = human.to(device)
    robot = None if robot is None else robot.to(device)
    cond_h, cond_r = model.conditions(human, robot)
    pred = time_inference(lambda: model.predictor.sample(cond_h, n), device, n_warmup, n_runs)
    out: dict[str, Any] = {"predictor_s": pred["mean_s"], "device": pred["device"], "n": n, "m": m}
    if model.refiner is not None:
        y_init = model.predictor.sample(cond_h, n)
        ref = time_inference(
            lambda: model.refiner.refine(y_init, cond_h, cond_r, m=m, agg=agg),
            device,
            n_warmup,
            n_runs,
        )
        out["refiner_s"] = ref["mean_s"]
    total = time_inference(
        lambda: model.predict(human, robot, n=n, m=m, agg=agg), device, n_warmup, n_runs
    )
    out["total_s"] = total["mean_s"]
    out["total_std_s"] = total["std_s"]
    return out
