"""How well a trained diffusion predictor denoises, noise level by noise level.

For TransFusion or HumanMAC model files, it noises the DCT of held-out windows to each level t.
It then prints the mean squared error of the network's clean-data estimate in the model's
working units, three ways: with the observation as condition, with it dropped, and with another
window's observation. Two references are printed with it. "hold" is the error of the held last
pose, which is the constant-pose baseline in DCT space. "zero" is the data's mean square.

An estimate no better than "hold" at the large t where DDIM starts (951 for 20 steps, 991 for
100) means the model has not learnt the overall motion yet. Its samples then scatter around the
held pose. This is what the ε-parameterised models of the CPU recipe show (docs/results.md).

    python scripts/diffusion_x0_error.py PATH/predictor.pt [--data hrc_sim] [--split val]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from hydra.utils import instantiate

from prediflow.data.catalog import compose_data_cfg
from prediflow.data.windows import fixed_windows
from prediflow.metrics.timing import device_name
from prediflow.models.predictors.base import DiffusionPredictor
from prediflow.tasks.store import load_predictor_file

TIMESTEPS = (50, 200, 500, 800, 900, 951, 981, 991)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ckpt", help="a predictor model file (TransFusion or HumanMAC)")
    ap.add_argument("--data", default="hrc_sim")
    ap.add_argument("--split", default="val", choices=("val", "test"))
    ap.add_argument("--windows", type=int, default=512, help="held-out windows (stride 30)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    dm = instantiate(compose_data_cfg(args.data))
    dm.setup()
    # Refuses a model file trained on other data (another data signature or window sizes).
    model = load_predictor_file(args.ckpt, dm).eval()
    if not isinstance(model, DiffusionPredictor):
        raise SystemExit(f"{args.ckpt} holds a {type(model).__name__}, not a diffusion predictor")
    trials = dm.trials[args.split]
    idx = fixed_windows(trials, model.n_frames, 30)
    keep = np.linspace(0, len(idx) - 1, min(args.windows, len(idx))).round().astype(int)
    win = np.stack([trials[i].human[s : s + model.n_frames] for i, s in (idx[k] for k in keep)])
    x0, cond = model.split_window(torch.from_numpy(win).float().flatten(2))  # (B, L, D) each
    g = torch.Generator().manual_seed(args.seed)
    shuffled = cond[torch.randperm(len(cond), generator=g)]
    diff = model.diffusion
    print(
        f"{args.ckpt}: {type(model).__name__}, prediction={diff.prediction}; "
        f"{len(x0)} {args.data} {args.split} windows; {device_name(torch.device('cpu'))}"
    )
    print(f"hold (constant pose) {(cond - x0).pow(2).mean():.4f}   zero {x0.pow(2).mean():.4f}")
    print("    t   alpha_hat   with cond   no cond   other window's cond")
    for t in TIMESTEPS:
        errs = [diff.x0_error(model.net, x0, c, t, g) for c in (cond, None, shuffled)]
        print(f"{t:5d}   {diff.alpha_hat[t]:.2e}   " + "   ".join(f"{e:9.4f}" for e in errs))


if __name__ == "__main__":
    main()
