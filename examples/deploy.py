"""Deploy a trained model: one prediction from a real test window, then a 60 Hz stream.

    python examples/deploy.py outputs/main/checkpoints/prediflow.pt
    python examples/deploy.py MODEL --n 10 --m 2 --frames 300    # settings for a 60 Hz loop

1. Load the model file. Only torch and prediflow are needed, no Lightning and no Hydra.
2. Take a real test window of the model's own dataset. The data are rebuilt from this
   repository's ``conf/data`` (cached under ``--cache-dir``); next to a robot, the tracker and
   the robot's forward kinematics give these arrays instead.
3. ``predict`` with the model's input contract (``prediflow/pipeline.py``): ``human_obs``
   (T_o, J, 3) and ``robot_obs`` (T_o, K, 3), in metres, in the training data's frame (the
   robot-base frame, z up, for the bundled datasets), at the data's frame rate. It returns
   (S, T_p, J, 3) futures.
4. Stream the test trial frame by frame at the data rate with ``StreamingPredictor``. Once
   T_o frames are buffered, every ``--every``-th push predicts; the other pushes only buffer.
   The script prints the p50 / p90 latency of the predicting pushes against their budget,
   ``every / fps`` (16.7 ms for every frame at 60 Hz).
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from prediflow.pipeline import StreamingPredictor, load_pipeline

if TYPE_CHECKING:
    from prediflow.pipeline import PrediFlow

log = logging.getLogger("deploy")


def load_test_data(model_file: str | Path, cache_dir: str | Path) -> Any:
    """The set-up data module of the dataset the model file was trained on."""
    from hydra.utils import instantiate

    from prediflow.modelfile import load_model_file
    from prediflow.tasks.evaluate import eval_data_config

    blob = load_model_file(model_file)
    dm = instantiate(
        eval_data_config(blob["config"].get("data"), None, str(cache_dir), model_file)
    )
    dm.prepare_data()
    dm.setup()
    return dm


def predict_once(model: PrediFlow, dm: Any, index: int, n: int, m: int) -> dict[str, Any]:
    """Predict test window ``index`` and score it against its true future (metres).

    Returns:
        ``{"samples": (S, T_p, J, 3), "ade_best", "ade_median"}``. ADE per sample is the
        L2 norm of the flattened J x 3 pose per frame, averaged over the T_p frames.
    """
    window = dm.eval_dataset("test")[index]
    human_obs = window["human"][: model.t_obs]  # (T_o, J, 3) metres
    robot_obs = window["robot"][: model.t_obs] if model.needs_robot else None  # (T_o, K, 3)
    future = window["human"][model.t_obs :]  # (T_p, J, 3), the truth
    samples = model.predict(human_obs, robot_obs, n=n, m=m, agg="mean")  # (S, T_p, J, 3), S = n
    ade = (samples - future).flatten(-2).norm(dim=-1).mean(dim=-1)  # (S,)
    return {
        "samples": samples,
        "ade_best": float(ade.min()),
        "ade_median": float(ade.median()),
    }


def stream_trial(
    model: PrediFlow,
    human: np.ndarray,
    robot: np.ndarray | None,
    fps: float,
    n: int,
    m: int,
    every: int = 1,
    pace: bool = True,
) -> list[float]:
    """Push frames one at a time at ``fps``; return the latency (s) of every predicting push.

    Args:
        human: (T, J, 3) frames of one trial; robot: (T, K, 3) frames or ``None``.
        every: predict on every ``every``-th frame, only buffer the others.
        pace: sleep until each frame's time, as a live tracker would deliver them.
    """
    stream = StreamingPredictor(model, n=n, m=m, agg="mean")
    latencies = []
    start = time.perf_counter()
    for t in range(len(human)):
        if pace:
            time.sleep(max(0.0, start + t / fps - time.perf_counter()))
        human_frame, robot_frame = human[t], None if robot is None else robot[t]  # (J, 3), (K, 3)
        predict = t % every == 0  # predict on every k-th frame, only buffer the others
        tic = time.perf_counter()
        futures = stream.push(human_frame, robot_frame, predict)  # (S, T_p, J, 3) or None
        if futures is not None:
            latencies.append(time.perf_counter() - tic)
    return latencies


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the example; return what it printed, as numbers."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", help="a model file, e.g. outputs/main/checkpoints/prediflow.pt")
    parser.add_argument("--n", type=int, default=50, help="N coarse predictions (paper: 50)")
    parser.add_argument("--m", type=int, default=10, help="M residuals each (paper: 10)")
    parser.add_argument("--window", type=int, default=0, help="test window to predict")
    parser.add_argument("--frames", type=int, default=240, help="frames to stream")
    parser.add_argument("--every", type=int, default=1, help="predict on every k-th frame")
    parser.add_argument("--no-pace", action="store_true", help="stream as fast as possible")
    parser.add_argument(
        "--cache-dir",
        default=os.environ.get("PREDIFLOW_CACHE", ".cache/prediflow"),
        help="dataset cache (as paths.cache_dir)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.manual_seed(0)

    model_file = args.model
    model = load_pipeline(model_file)  # e.g. "outputs/main/checkpoints/prediflow.pt"
    dm = load_test_data(model_file, args.cache_dir)
    robot = (
        f", robot_obs (T_o={model.t_obs}, K={model.n_keypoints}, 3)" if model.needs_robot else ""
    )
    log.info(
        "model: human_obs (T_o=%d, J=%d, 3)%s in metres at %g Hz -> %d future frames",
        model.t_obs,
        model.n_joints,
        robot,
        dm.fps,
        model.t_pred,
    )
    one = predict_once(model, dm, args.window, args.n, args.m)
    log.info(
        "test window %d: %s samples, ADE best %.3f m, median %.3f m",
        args.window,
        tuple(one["samples"].shape),
        one["ade_best"],
        one["ade_median"],
    )

    trial = dm.trials["test"][0]
    frames = slice(0, args.frames)
    robot_frames = trial.robot[frames] if model.needs_robot else None
    latencies = stream_trial(
        model,
        trial.human[frames],
        robot_frames,
        dm.fps,
        args.n,
        args.m,
        args.every,
        not args.no_pace,
    )
    budget = args.every / dm.fps  # a prediction may take until the next predicting frame
    p50, p90 = (float(np.percentile(latencies, q)) for q in (50, 90))
    verdict = "fits" if p90 <= budget else "does not fit: lower --n / --m, or raise --every"
    log.info(
        "stream at %g Hz, N=%d, M=%d, predicting every %d frame(s): %d predictions, "
        "latency p50 %.1f ms, p90 %.1f ms (budget %.1f ms: %s)",
        dm.fps,
        args.n,
        args.m,
        args.every,
        len(latencies),
        1e3 * p50,
        1e3 * p90,
        1e3 * budget,
        verdict,
    )
    return {**one, "latencies": latencies, "p50_s": p50, "p90_s": p90, "budget_s": budget}


if __name__ == "__main__":
    main()
