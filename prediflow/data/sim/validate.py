"""Plausibility checks of simulated (or recorded) trials: bones, speeds, contact, handovers."""

from __future__ import annotations

import numpy as np

from prediflow.data.trial import Trial

HANDOVER_LABELS = ("handover_h2r", "handover_r2h")


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances from points to segments, per frame.

    Args:
        p: (T, J, 3) points.
        a: (T, S, 3) segment starts.
        b: (T, S, 3) segment ends.

    Returns:
        (T, J, S) distances.
    """
    ab = (b - a)[:, None]  # (T, 1, S, 3)
    ap = p[:, :, None] - a[:, None]  # (T, J, S, 3)
    t = np.clip(np.sum(ap * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)


def _robot_segments(trial: Trial, links: tuple[tuple[int, int], ...] | None) -> tuple:
    K = trial.robot.shape[1]
    links = links or tuple((k, k + 1) for k in range(K - 1))  # a serial chain by default
    i, j = np.array(links).T
    return trial.robot[:, i], trial.robot[:, j]


def validate_trials(
    trials: list[Trial],
    margin: float = 0.05,
    links: tuple[tuple[int, int], ...] | None = None,
) -> dict:
    """Summarise how plausible the motion is.

    Args:
        trials: trials with human poses and (optionally) robot keypoints and events.
        margin: a human joint closer than this to a robot link segment counts as penetration.
        links: robot link segments as keypoint index pairs (default: consecutive keypoints).

    Returns:
        A flat dict: ``bone_std_max`` (m, max over bones and trials of the per-trial std of a
        bone's length), ``wrist_speed_p50/p99`` and ``joint_speed_p99`` (m/s),
        ``wrist_acc_p99`` (m/s^2), ``penetration_share`` (frames outside handover labels with any
        joint within ``margin`` of a robot segment, over all such frames),
        ``penetration_share_handover`` (the same inside handover frames), ``handover_dist_mean``
        and ``handover_dist_max`` (m, per handover segment the closest hand-to-tool-tip distance;
        segments cut off by the end of the recording are left out),
        ``n_handovers``, and ``robot_speed_ratio_max`` (peak joint speed over a 3.14 rad/s limit).
    """
    bone_std, wrist_v, all_v, wrist_a = [], [], [], []
    pen_out = pen_in = n_out = n_in = 0
    hand_dists, robot_ratio = [], 0.0
    for tr in trials:
        names = tr.skeleton.joint_names
        par = np.array(tr.skeleton.parents)
        child = np.nonzero(par >= 0)[0]
        bones = np.linalg.norm(tr.human[:, child] - tr.human[:, par[child]], axis=-1)  # (T, B)
        bone_std.append(float(bones.std(0).max()))
        vel = np.gradient(tr.human.astype(np.float64), axis=0) * tr.fps  # (T, J, 3)
        acc = np.gradient(vel, axis=0) * tr.fps
        wrists = [names.index(n) for n in names if "wrist" in n]
        wrist_v.append(np.linalg.norm(vel[:, wrists], axis=-1).ravel())
        wrist_a.append(np.linalg.norm(acc[:, wrists], axis=-1).ravel())
        all_v.append(np.linalg.norm(vel, axis=-1).ravel())
        if tr.robot is None:
            continue
        a, b = _robot_segments(tr, links)
        close = point_segment_distance(tr.human, a, b).min(axis=(1, 2)) < margin  # (T,)
        if tr.events is not None and tr.event_names is not None:
            hidx = [tr.event_names.index(n) for n in HANDOVER_LABELS if n in tr.event_names]
            in_h = np.isin(tr.events, hidx)
        else:
            in_h = np.zeros(tr.n_frames, dtype=bool)
        pen_out += int((close & ~in_h).sum())
        n_out += int((~in_h).sum())
        pen_in += int((close & in_h).sum())
        n_in += int(in_h.sum())
        if tr.robot_q is not None:
            qd = np.abs(np.gradient(tr.robot_q.astype(np.float64), axis=0)) * tr.fps
            robot_ratio = max(robot_ratio, float(qd.max() / np.pi))
        hands = [names.index(n) for n in names if n.endswith("hand")]
        tip = tr.robot[:, -1]
        for seg in tr.meta.get("segments", []):
            complete = seg.get("t1", 0.0) * tr.fps <= tr.n_frames  # not cut off by the end
            if seg["label"] in HANDOVER_LABELS and seg["end"] > seg["start"] and complete:
                sl = slice(seg["start"], seg["end"])
                d = np.linalg.norm(tr.human[sl][:, hands] - tip[sl][:, None], axis=-1)
                hand_dists.append(float(d.min()))
    wv, av, wa = np.concatenate(wrist_v), np.concatenate(all_v), np.concatenate(wrist_a)
    return {
        "bone_std_max": max(bone_std),
        "wrist_speed_p50": float(np.percentile(wv, 50)),
        "wrist_speed_p99": float(np.percentile(wv, 99)),
        "joint_speed_p99": float(np.percentile(av, 99)),
        "wrist_acc_p99": float(np.percentile(wa, 99)),
        "penetration_share": pen_out / max(n_out, 1),
        "penetration_share_handover": pen_in / max(n_in, 1),
        "n_handovers": len(hand_dists),
        "handover_dist_mean": float(np.mean(hand_dists)) if hand_dists else float("nan"),
        "handover_dist_max": float(np.max(hand_dists)) if hand_dists else float("nan"),
        "robot_speed_ratio_max": robot_ratio,
    }
