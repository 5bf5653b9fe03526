"""Interaction probe: how much does the robot's (or partner's) past tell about the person's future?

Two ridge regressions on DCT features, fit on the training split and scored on held-out windows:

* human-only: features = ``to_dct(pad_last_frame(human_obs_flat, T), L)`` flattened (L x 3J);
* robot-informed: the same plus ``to_dct(pad_last_frame(robot_obs_flat, T), L)`` (L x 3K).

Both predict the T_p future frames as offsets from the last observed pose. Features are
standardised on the training windows and the ridge penalty is ``ridge * n_train`` (the mean
eigenvalue of the standardised Gram matrix times ``ridge``). The normal equations are accumulated
over chunks of windows, so the full study fits in memory. Scores use the project's ADE (per frame
the L2 norm of the flattened 3J error, mean over frames, mean over windows). The per-event
breakdown labels each window by the most interactive event among its future frames
(``handover_r2h > handover_h2r > assist > avoid > wait > manipulate > idle``, the simulator's
labels); a window whose future frames carry none of those (e.g. the handover recordings'
``approach`` / ``transfer`` / ``retreat`` phases) takes the label of most of its future frames,
the rule of the evaluation's per-phase groups (:func:`prediflow.data.events.window_group`).
Works on any data with a second stream: the simulator's robot or the handover giver.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import torch

from prediflow.data.events import PRIORITY, window_group
from prediflow.data.trial import Trial
from prediflow.data.windows import evenly_kept, fixed_windows
from prediflow.ops.dct import to_dct
from prediflow.ops.padding import pad_last_frame

RANK = PRIORITY


def _chunks(
    trials: list[Trial],
    t_obs: int,
    t_pred: int,
    stride: int,
    n_dct: int,
    chunk: int = 2048,
    max_windows: int | None = None,
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]]:
    """Yield ``(human features, robot features, future offsets, labels)`` per chunk of windows."""
    T = t_obs + t_pred
    idx = evenly_kept(fixed_windows(trials, T, stride), max_windows)  # (W, 2)
    if len(idx) == 0:
        raise ValueError(f"no trial is long enough for a window of {T} frames")
    for c in range(0, len(idx), chunk):
        part = idx[c : c + chunk]
        W = len(part)
        hum = np.stack([trials[i].human[s : s + T] for i, s in part]).reshape(W, T, -1)
        rob = np.stack([trials[i].robot[s : s + T] for i, s in part]).reshape(W, T, -1)
        hum, rob = hum.astype(np.float64), rob.astype(np.float64)  # (W, T, 3J), (W, T, 3K)
        f_h = to_dct(pad_last_frame(torch.from_numpy(hum[:, :t_obs]), T), n_dct)
        f_r = to_dct(pad_last_frame(torch.from_numpy(rob[:, :t_obs]), T), n_dct)
        y = (hum[:, t_obs:] - hum[:, t_obs - 1 : t_obs]).reshape(W, -1)  # (W, T_p * 3J)
        labels = [window_label(trials[i], s + t_obs, s + T) for i, s in part]
        yield f_h.reshape(W, -1).numpy(), f_r.reshape(W, -1).numpy(), y, labels


def window_label(trial: Trial, start: int, stop: int) -> str:
    """The label of frames ``[start, stop)`` of a trial (the predicted frames of a window).

    The first of :data:`RANK` present there; else the label of most of those frames; ``idle``
    for a trial without events.
    """
    if trial.events is None:
        return "idle"
    # The evaluation's rule with every present label counting (min_frames=1): the most
    # interactive of RANK present, else the label of most frames.
    return window_group(trial.events[start:stop], trial.event_names, min_frames=1)


class _Ridge:
    """Ridge regression from accumulated sufficient statistics (standardised features).

    The standardised Gram matrix is eigendecomposed once (``G = V diag(lam) V^T``), so each
    penalty ``r`` costs one scaling: ``w_std = V diag(1 / (lam + r n)) V^T b``, the solution of
    ``(G + r n I) w_std = b``. Held-out features projected once onto ``V`` (:meth:`basis`) are
    then scored at every penalty without solving again (:meth:`predict_basis`).
    """

    def __init__(self, d: int, k: int):
        self.n, self.sx, self.sxx = 0, np.zeros(d), np.zeros((d, d))
        self.sy, self.sxy = np.zeros(k), np.zeros((d, k))
        self._eig: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        self.n += len(x)
        self.sx += x.sum(0)
        self.sxx += x.T @ x
        self.sy += y.sum(0)
        self.sxy += x.T @ y
        self._eig = None

    def _factor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lam, V, V^T b)`` of the standardised problem, computed once per statistics."""
        if self._eig is None:
            n = self.n
            self.mu, self.ym = self.sx / n, self.sy / n
            cov = self.sxx - n * np.outer(self.mu, self.mu)  # centred Gram
            cxy = self.sxy - n * np.outer(self.mu, self.ym)
            self.sd = np.sqrt(np.maximum(np.diag(cov) / n, 0.0)) + 1e-8
            lam, vec = np.linalg.eigh(cov / np.outer(self.sd, self.sd))
            self._eig = (lam, vec, vec.T @ (cxy / self.sd[:, None]))
        return self._eig

    def _scale(self, ridge: float) -> np.ndarray:
        lam = self._factor()[0]
        return 1.0 / (np.maximum(lam, 0.0) + ridge * self.n)  # (d,); G is PSD: lam >= 0

    def solve(self, ridge: float) -> None:
        _, vec, vb = self._factor()
        w_std = (vec * self._scale(ridge)) @ vb  # (d, k)
        self.w = w_std / self.sd[:, None]  # back to raw feature units

    def basis(self, x: np.ndarray) -> np.ndarray:
        """(W, d) raw features -> (W, d) standardised features in the Gram's eigenbasis."""
        vec = self._factor()[1]  # sets mu and sd
        return ((x - self.mu) / self.sd) @ vec

    def predict_basis(self, z: np.ndarray, ridge: float) -> np.ndarray:
        """Predict from :meth:`basis` features at penalty ``ridge`` (no solve)."""
        return (z * self._scale(ridge)) @ self._factor()[2] + self.ym

    def leading(self, d: int) -> _Ridge:
        """The statistics of the first ``d`` features only: a regression on a feature prefix.

        Its sums are sub-blocks of these, so one pass over the windows serves both regressions.
        """
        sub = _Ridge(0, 0)
        sub.n, sub.sx, sub.sxx = self.n, self.sx[:d].copy(), self.sxx[:d, :d].copy()
        sub.sy, sub.sxy = self.sy.copy(), self.sxy[:d].copy()
        return sub

    def predict(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mu) @ self.w + self.ym


def _ade(pred: np.ndarray, y: np.ndarray, t_pred: int) -> np.ndarray:
    err = (pred - y).reshape(len(y), t_pred, -1)
    return np.linalg.norm(err, axis=-1).mean(-1)  # (W,)


def interaction_probe(
    trials: list[Trial],
    t_obs: int = 30,
    t_pred: int = 120,
    n_dct: int = 20,
    stride: int = 30,
    ridge: float | Sequence[float] = 1e-2,
    max_windows: int | None = None,
) -> dict:
    """Compare a robot-informed and a human-only linear predictor on held-out windows.

    Args:
        trials: trials with ``split`` set and a robot stream.
        t_obs: observed frames.
        t_pred: predicted frames.
        n_dct: DCT coefficients kept of the padded observation.
        stride: window stride of the held-out windows (training windows use ``stride // 3``).
        ridge: penalty relative to the number of training windows (features standardised), or
            several: each of the two regressions then takes the one with the lowest ADE on the
            ``val`` windows (so read ``test``, not ``val`` or ``heldout``, as held out). A small
            training set with many features (the handover recordings: ~1000 windows, 3480
            features) overfits at a penalty that suits the simulated study.
        max_windows: at most this many windows per held-out split, kept evenly as the
            evaluation keeps them (``data.max_eval_windows``; None: all).

    Returns:
        ``{split: {"ade_human", "ade_robot", "gain" (= 1 - ade_robot / ade_human), "n",
        "ridge_human", "ridge_robot", "per_event": {label: {same keys but the ridges}}}}``
        for ``val``, ``test``, ``heldout`` (the two pooled) and ``ood`` (recordings never
        trained on, where the data have them); splits without trials are left out.
        ``per_event`` lists :data:`RANK` labels first, in that order, then the others in the
        order of the trials' label vocabulary.

    Raises:
        ValueError: without training trials or robot streams, or with several penalties and
            no ``val`` trials to choose among them.
    """
    ridges = [float(ridge)] if isinstance(ridge, int | float) else [float(r) for r in ridge]
    if not ridges:
        raise ValueError("interaction_probe needs at least one ridge penalty")
    train = [t for t in trials if t.split == "train"]
    if not train:
        raise ValueError("interaction_probe needs training trials")
    if any(t.robot is None for t in trials):
        raise ValueError("interaction_probe needs a robot stream in every trial")
    # One pass accumulates the robot-informed regression's sums; the human-only features are
    # their prefix, so its sums are the leading blocks (the Gram products dominate the cost).
    fit_r, d_h = None, 0
    for f_h, f_r, y, _ in _chunks(train, t_obs, t_pred, max(stride // 3, 1), n_dct):
        if fit_r is None:
            fit_r, d_h = _Ridge(f_h.shape[1] + f_r.shape[1], y.shape[1]), f_h.shape[1]
        fit_r.add(np.concatenate([f_h, f_r], 1), y)
    fit_h = fit_r.leading(d_h)
    held_chunks = {
        split: list(_chunks(held, t_obs, t_pred, stride, n_dct, max_windows=max_windows))
        for split in ("val", "test", "ood")
        if (held := [t for t in trials if t.split == split])
    }
    chosen = {"human": ridges[0], "robot": ridges[0]}
    if len(ridges) > 1:
        if "val" not in held_chunks:
            raise ValueError("interaction_probe: choosing among ridge penalties needs val trials")
        chunks = held_chunks["val"]
        for name, fit, features in (
            ("human", fit_h, lambda f_h, f_r: f_h),
            ("robot", fit_r, lambda f_h, f_r: np.concatenate([f_h, f_r], 1)),
        ):
            # each val chunk projected once; every penalty is then one scaling of it
            bases = [(fit.basis(features(f_h, f_r)), y) for f_h, f_r, y, _ in chunks]
            scores = [
                float(
                    np.concatenate(
                        [_ade(fit.predict_basis(z, r), y, t_pred) for z, y in bases]
                    ).mean()
                )
                for r in ridges
            ]
            chosen[name] = ridges[int(np.argmin(scores))]
    fit_h.solve(chosen["human"])
    fit_r.solve(chosen["robot"])

    def summary(e_h: np.ndarray, e_r: np.ndarray) -> dict:
        h, r = float(e_h.mean()), float(e_r.mean())
        return {"ade_human": h, "ade_robot": r, "gain": 1.0 - r / h, "n": len(e_h)}

    out, pooled = {}, {"h": [], "r": [], "lab": []}
    for split, chunks in held_chunks.items():
        e_h, e_r, lab = [], [], []
        for f_h, f_r, y, labels in chunks:
            e_h.append(_ade(fit_h.predict(f_h), y, t_pred))
            e_r.append(_ade(fit_r.predict(np.concatenate([f_h, f_r], 1)), y, t_pred))
            lab += labels
        if split != "ood":
            pooled["h"] += e_h
            pooled["r"] += e_r
            pooled["lab"] += lab
        out[split] = (np.concatenate(e_h), np.concatenate(e_r), np.array(lab))
    if pooled["h"]:
        out["heldout"] = (
            np.concatenate(pooled["h"]),
            np.concatenate(pooled["r"]),
            np.array(pooled["lab"]),
        )
    vocabulary = [n for t in trials for n in (t.event_names or ())]
    order = list(dict.fromkeys([*RANK, *vocabulary]))
    result = {}
    for split in ("val", "test", "heldout", "ood"):
        if split not in out:
            continue
        e_h, e_r, lab = out[split]
        res = summary(e_h, e_r) | {"ridge_human": chosen["human"], "ridge_robot": chosen["robot"]}
        res["per_event"] = {
            n: summary(e_h[lab == n], e_r[lab == n]) for n in order if (lab == n).any()
        }
        result[split] = res
    return result
