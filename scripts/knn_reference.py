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

import numpy as np
import torch

from prediflow.data import load_trials
from prediflow.data.windows import fixed_windows
from prediflow.metrics.displacement import per_window_metrics
from prediflow.metrics.timing import device_name

CHUNK = 200


def window_features(
    trials: list, t_obs: int, t_pred: int, stride: int
) -> tuple[np.ndarray, torch.Tensor]:
    """Features (W, F) and futures relative to the last observed pose (W, T_p, 3J)."""
    idx = fixed_windows(trials, t_obs + t_pred, stride)
    hum = np.stack([trials[i].human[s : s + t_obs + t_pred] for i, s in idx])
    hum = hum.reshape(len(idx), t_obs + t_pred, -1).astype(np.float32)  # (W, T, 3J)
    last = hum[:, t_obs - 1 : t_obs]  # (W, 1, 3J)
    rel = (hum[:, :t_obs] - last)[:, ::3].reshape(len(idx), -1)
    feats = np.concatenate([rel, last[:, 0]], axis=1)
    return feats, torch.from_numpy(hum[:, t_obs:] - last)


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
    f_tr, y_tr = window_features(train, args.t_obs, args.t_pred, args.stride)
    f_te, y_te = window_features(test, args.t_obs, args.t_pred, 30)
    mu, sd = f_tr.mean(0), f_tr.std(0) + 1e-6
    a, b = torch.from_numpy((f_tr - mu) / sd), torch.from_numpy((f_te - mu) / sd)
    print(f"{args.data}: {len(f_tr)} training windows, {len(f_te)} test windows (stride 30)")
    print(f"machine: {device_name(torch.device('cpu'))}, torch {torch.__version__}")
    const = per_window_metrics(
        torch.zeros_like(y_te)[:, None].unflatten(-1, (-1, 3)), y_te.unflatten(-1, (-1, 3))
    )
    print(f"constant pose: ADE {const['ade_best'].mean():.4f}  FDE {const['fde_best'].mean():.4f}")
    print("shrink   ADE best  ADE median   FDE best  FDE median")
    starts = range(0, len(b), CHUNK)  # test windows per distance computation
    neighbours = [
        torch.cdist(b[c : c + CHUNK], a).topk(args.k, largest=False).indices for c in starts
    ]
    keys = ("ade_best", "ade_median", "fde_best", "fde_median")
    for s in (1.0, 0.7, 0.5, 0.3, 0.0):
        sums = dict.fromkeys(keys, 0.0)
        for c, nn in zip(starts, neighbours, strict=True):
            samp = y_tr[nn]  # (w, K, T_p, 3J)
            mean = samp.mean(1, keepdim=True)
            samp = mean + s * (samp - mean)
            truth = y_te[c : c + CHUNK]  # (w, T_p, 3J)
            m = per_window_metrics(samp.unflatten(-1, (-1, 3)), truth.unflatten(-1, (-1, 3)))
            for k in keys:
                sums[k] += m[k].sum().item()
        print(f"{s:6.1f}   " + "   ".join(f"{sums[k] / len(b):8.4f}" for k in keys))


if __name__ == "__main__":
    main()
