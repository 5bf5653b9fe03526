"""A non-parametric reference sampler: the futures of the nearest training windows.

For every test window of the simulated study, the 50 training windows whose observed human motion
is closest (standardised features: the observed poses relative to the last observed pose, every
third frame, plus the last observed pose itself) lend their futures, relative to their own last
pose, as 50 samples. This sampler is roughly calibrated by construction: it draws what followed
similar observations. Shrinking the samples toward their mean by a factor s in [0, 1] trades
diversity for median accuracy.

It prints best/median-of-50 ADE and FDE (the project's flattened-3J convention) for several
factors next to the constant-pose baseline, so one can see which of the four
"beats the constant pose" criteria a calibrated sampler meets on this data. Human-only features:
the predictors of the zoo do not see the robot either.

    python scripts/knn_reference.py [--data hrc_sim] [--k 50] [--stride 15]
"""

from __future__ import annotations

import argparse

import torch

from prediflow.data import load_trials
from prediflow.data.windows import fixed_windows
from prediflow.knn import fit_reference, knn_neighbours, neighbour_futures
from prediflow.metrics.displacement import per_window_metrics
from prediflow.metrics.timing import device_name

CHUNK = 200


def test_windows(trials: list, t_obs: int, t_pred: int, stride: int) -> torch.Tensor:
    """The human motion of every fixed-stride window of ``trials``, (W, T_o + T_p, J, 3)."""
    idx = fixed_windows(trials, t_obs + t_pred, stride)
    return torch.stack([torch.from_numpy(trials[i].human[s : s + t_obs + t_pred]) for i, s in idx])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="hrc_sim")
    ap.add_argument("--k", type=int, default=50, help="samples (neighbours) per window")
    ap.add_argument("--stride", type=int, default=15, help="stride of the training windows")
    ap.add_argument("--t-obs", type=int, default=30)
    ap.add_argument("--t-pred", type=int, default=120)
    args = ap.parse_args()
    trials = load_trials(args.data)
    train = [t for t in trials if t.split == "train"]
    test = [t for t in trials if t.split == "test"]
    ref = fit_reference(train, args.t_obs, args.t_pred, args.stride)
    hum = test_windows(test, args.t_obs, args.t_pred, 30)  # (W, T, J, 3)
    obs, truth = hum[:, : args.t_obs], hum[:, args.t_obs :]
    print(f"{args.data}: {ref.n_windows} training windows, {len(hum)} test windows (stride 30)")
    print(f"machine: {device_name(torch.device('cpu'))}, torch {torch.__version__}")
    held = obs[:, -1:].expand_as(truth)[:, None]  # (W, 1, T_p, J, 3)
    const = per_window_metrics(held, truth)
    print(f"constant pose: ADE {const['ade_best'].mean():.4f}  FDE {const['fde_best'].mean():.4f}")
    print("shrink   ADE best  ADE median   FDE best  FDE median")
    starts = range(0, len(hum), CHUNK)  # test windows per distance computation
    neighbours = [knn_neighbours(ref, obs[c : c + CHUNK], args.k)[1] for c in starts]
    keys = ("ade_best", "ade_median", "fde_best", "fde_median")
    for s in (1.0, 0.7, 0.5, 0.3, 0.0):
        sums = dict.fromkeys(keys, 0.0)
        for c, nn in zip(starts, neighbours, strict=True):
            samp = neighbour_futures(ref, nn, obs[c : c + CHUNK, -1])  # (w, K, T_p, J, 3)
            mean = samp.mean(1, keepdim=True)
            m = per_window_metrics(mean + s * (samp - mean), truth[c : c + CHUNK])
            for k in keys:
                sums[k] += m[k].sum().item()
        print(f"{s:6.1f}   " + "   ".join(f"{sums[k] / len(hum):8.4f}" for k in keys))


if __name__ == "__main__":
    main()
