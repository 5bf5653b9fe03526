"""Full-body pose synthesis from a handful of driving signals, vectorised over time.

The person is driven by a :class:`HumanScript` of minimum-jerk tracks: two hand targets, two
ankle positions (steps lift the foot), facing direction, an extra lean (leaning away), a gaze
focus and a 0..1 weight that turns the gaze to the robot's tool tip. The pose follows:

* trunk: the smallest forward lean that keeps both hand targets within reach (searched on a grid
  of leans, then dilated and smoothed so the body starts bending before the hand needs it), plus
  the subject's habitual lean; the torso turns towards far targets;
* pelvis: over the feet, shifted back as the trunk leans, at the height where the longer leg is at
  97.5 % of its length, so the knees stay slightly bent;
* arms and legs: analytic two-bone IK with a pole vector (elbow swivel, knees forward);
* head: yaw and pitch towards the gaze point, limited relative to the chest.

Every joint is its parent plus a rotated constant offset or the exact two-bone solution, so bone
lengths are constant by construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from prediflow.data.sim.signals import Track, smooth_noise
from prediflow.data.sim.skeleton import JOINT, JOINT_NAMES, Subject

UP = np.array([0.0, 0.0, 1.0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def _rot(R: np.ndarray, v: np.ndarray | list) -> np.ndarray:
    """Rotate a constant (3,) or per-frame (T, 3) vector by (T, 3, 3) rotations."""
    v = np.asarray(v, dtype=np.float64)
    return np.einsum("tij,j->ti", R, v) if v.ndim == 1 else np.einsum("tij,tj->ti", R, v)


def two_bone_ik(
    root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic two-bone IK (shoulder-elbow-wrist or hip-knee-ankle).

    Args:
        root: (T, 3) root joint.
        target: (T, 3) desired end joint; clamped to the reachable shell.
        l1: root-to-middle bone length.
        l2: middle-to-end bone length.
        pole: (T, 3) direction the middle joint bends towards (the swivel).

    Returns:
        ``(middle, end)`` (T, 3) each, with ``|middle - root| = l1`` and ``|end - middle| = l2``.
    """
    d_vec = target - root
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = d_vec / np.maximum(d, 1e-9)
    dc = np.clip(d, abs(l1 - l2) + 1e-3, 0.999 * (l1 + l2))
    a = (l1**2 - l2**2 + dc**2) / (2 * dc)
    r = np.sqrt(np.maximum(l1**2 - a**2, 0.0))
    n = _unit(pole - np.sum(pole * u, axis=-1, keepdims=True) * u)
    mid = root + a * u + r * n
    return mid, root + dc * u


def _softmin(a: np.ndarray, b: np.ndarray, tau: float = 0.01) -> np.ndarray:
    m = np.minimum(a, b)
    return m - tau * np.log(np.exp(-(a - m) / tau) + np.exp(-(b - m) / tau))


@dataclass
class HumanScript:
    """The driving tracks of one person over a trial (built by the task scheduler)."""

    hand: dict[str, Track]
    foot: dict[str, Track]
    yaw: Track
    lean: Track
    focus: Track
    gaze_robot: Track
    stance: Track
    meta: dict = field(default_factory=dict)

    @classmethod
    def start(
        cls,
        subject: Subject,
        center: np.ndarray,
        floor_z: float,
        hands: dict[str, np.ndarray],
        focus: np.ndarray,
    ) -> HumanScript:
        """Standing at ``center`` (xy) facing -x, hands at ``hands['l'|'r']``."""
        b = subject.bones
        feet = {
            s: Track(
                np.array(
                    [center[0], center[1] - sgn * subject.stance_w / 2, floor_z + b["ankle_h"]]
                )
            )
            for s, sgn in (("l", 1.0), ("r", -1.0))
        }  # facing -x, the person's left is -y
        return cls(
            hand={s: Track(hands[s]) for s in ("l", "r")},
            foot=feet,
            yaw=Track(np.pi),
            lean=Track(0.0),
            focus=Track(focus),
            gaze_robot=Track(0.0),
            stance=Track(np.asarray(center, dtype=float)),
        )

    def step_to(self, t0: float, center: np.ndarray, dur: float, lift: float = 0.05) -> float:
        """Shift the stance to ``center`` (xy); feet move one after the other if it is a step."""
        half_w = np.abs(self.foot["l"].last[1] - self.foot["r"].last[1]) / 2
        old = self.stance.last
        self.stance.move(t0, dur, center)
        if np.linalg.norm(np.asarray(center) - old) < 0.025:  # a weight shift, feet stay
            return t0 + dur
        lead = "l" if (center[1] - old[1]) < 0 else "r"  # step first with the foot on that side
        for k, s in enumerate((lead, "r" if lead == "l" else "l")):
            sgn = 1.0 if s == "l" else -1.0
            goal = np.array([center[0], center[1] - sgn * half_w, self.foot[s].last[2]])
            self.foot[s].move(t0 + k * 0.45 * dur, 0.55 * dur, goal, bump=np.array([0, 0, lift]))
        return t0 + dur


def proxemics(
    robot_tip: np.ndarray, feet_mid: np.ndarray, delay: float, fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """How strongly the person reacts to the robot's tool tip, one reaction delay later.

    Args:
        robot_tip: (T, 3) tool-tip positions.
        feet_mid: (T, 2) the person's stance centre.
        delay: the person's reaction delay in seconds.
        fps: frame rate.

    Returns:
        ``(prox, orient)``, (T,) each in [0, 1]: ``prox`` rises from 0 at 1.0 m between the tip
        and the chest to 1 at 0.5 m; ``orient`` (gaze drawn to the robot) is the tip's speed
        over 0.4 m/s while it is within 1.2 m.
    """
    T = len(robot_tip)
    chest_ref = np.concatenate([feet_mid, np.full((T, 1), 0.45)], -1)
    dist = np.linalg.norm(robot_tip - chest_ref, axis=-1)
    speed = np.linalg.norm(np.gradient(robot_tip, axis=0), axis=-1) * fps
    prox = np.clip((1.0 - dist) / 0.5, 0.0, 1.0)
    orient = np.clip(speed / 0.4, 0.0, 1.0) * np.clip((1.2 - dist) / 0.3, 0.0, 1.0)
    lag = int(round(delay * fps))
    out = []
    for x in (prox, orient):
        x = np.concatenate([np.full(lag, x[0]), x[: T - lag]])
        out.append(gaussian_filter1d(x, 0.1 * fps))
    return out[0], out[1]


def synthesize_pose(
    subject: Subject,
    script: HumanScript,
    robot_tip: np.ndarray,
    n_frames: int,
    fps: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Render the person's joints for every frame.

    Args:
        subject: body size and habits.
        script: the driving tracks.
        robot_tip: (T, 3) robot tool-tip positions (gaze target when ``gaze_robot`` is 1).
        n_frames: T.
        fps: frame rate.
        rng: source of the slow postural sway (hands, lean, facing).

    Returns:
        (T, J, 3) joint positions (no sensor noise), J = 24 in ``JOINT_NAMES`` order.
    """
    b = subject.bones
    T = n_frames
    hand_t = {s: script.hand[s].render(T, fps) for s in ("l", "r")}  # (T, 3)
    foot = {s: script.foot[s].render(T, fps) for s in ("l", "r")}  # (T, 3)
    for s in ("l", "r"):  # slow sway of the hands around their targets
        hand_t[s] += smooth_noise(T, 3, 0.3 * fps, 0.4 * subject.fidget, rng)
    yaw0 = script.yaw.render(T, fps)[:, 0] + smooth_noise(T, 1, 1.0 * fps, 0.03, rng)[:, 0]
    lean_extra = script.lean.render(T, fps)[:, 0] + smooth_noise(T, 1, 1.0 * fps, 0.02, rng)[:, 0]
    focus = script.focus.render(T, fps)
    w_gaze = np.clip(script.gaze_robot.render(T, fps), 0.0, 1.0)  # (T, 1)
    feet_mid = (foot["l"][:, :2] + foot["r"][:, :2]) / 2  # (T, 2)

    # Proxemic reflex: as the robot's tool tip comes close to the chest, the trunk leans away
    # and the weight shifts back over the heels, one reaction delay later (the person follows
    # what they saw the robot do); a moving robot nearby also draws the gaze.
    prox, orient = proxemics(robot_tip, feet_mid, subject.delay, fps)
    w_gaze = np.maximum(w_gaze, orient[:, None])
    shift = 0.15 * subject.avoid_gain * prox  # (T,) metres back, up to 4.5 cm

    # Torso turn towards far targets (weighted by how far forward each hand reaches).
    fwd0 = np.stack([np.cos(yaw0), np.sin(yaw0)], -1)  # (T, 2)
    lat0 = np.stack([-np.sin(yaw0), np.cos(yaw0)], -1)
    weights, angles = [], []
    for s in ("l", "r"):
        rel = hand_t[s][:, :2] - feet_mid
        f, lat = np.sum(rel * fwd0, -1), np.sum(rel * lat0, -1)
        weights.append(np.maximum(f - 0.2, 0.0) ** 2 + 1e-3)
        angles.append(np.arctan2(lat, np.maximum(f, 0.1)))
    ang = (weights[0] * angles[0] + weights[1] * angles[1]) / (weights[0] + weights[1])
    ang = gaussian_filter1d(ang, 0.1 * fps)
    twist = np.clip(0.45 * ang, -0.45, 0.45)
    yaw = yaw0 + 0.2 * ang

    def trunk(lean: np.ndarray) -> dict[str, np.ndarray]:
        fwd = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(T)], -1)
        back = 0.02 - 0.14 * np.sin(np.maximum(lean, 0.0)) - shift
        pelvis_xy = feet_mid + fwd[:, :2] * back[:, None]
        R_p = _rz(yaw)
        z_hip = []
        leg = 0.99 * (b["thigh"] + b["shank"])
        for s, sgn in (("l", 1.0), ("r", -1.0)):
            hxy = pelvis_xy + _rot(R_p, [0.0, sgn * b["pelvis_hip_w"], 0.0])[:, :2]
            horiz2 = np.sum((hxy - foot[s][:, :2]) ** 2, -1)
            z_hip.append(foot[s][:, 2] + np.sqrt(np.maximum(leg**2 - horiz2, 0.01)))
        zh = _softmin(z_hip[0], z_hip[1]) - 0.03 * np.sin(np.maximum(lean, 0.0))
        pelvis = np.concatenate([pelvis_xy, (zh + b["pelvis_hip_h"])[:, None]], -1)
        R_s = _rz(yaw + 0.4 * twist) @ _ry(0.45 * lean)
        R_c = _rz(yaw + twist) @ _ry(lean)
        spine = pelvis + _rot(R_s, [0.0, 0.0, b["spine"]])
        chest = spine + _rot(R_c, [0.0, 0.0, b["chest"]])
        out = {
            "pelvis": pelvis,
            "spine": spine,
            "chest": chest,
            "R_c": R_c,
            "R_p": R_p,
            "neck": chest + _rot(R_c, [0.01, 0.0, b["neck"]]),
        }
        for s, sgn in (("l", 1.0), ("r", -1.0)):
            out[f"{s}_hip"] = pelvis + _rot(
                R_p, [0.0, sgn * b["pelvis_hip_w"], -b["pelvis_hip_h"]]
            )
            clav = chest + _rot(R_c, [0.0, sgn * b["clavicle_w"], b["clavicle_h"]])
            out[f"{s}_clavicle"] = clav
            out[f"{s}_shoulder"] = clav + _rot(R_c, [0.0, sgn * b["shoulder_w"], 0.0])
        return out

    # Lean: the smallest lean on a grid that brings both hand targets within comfortable reach.
    base = np.maximum(0.06 + subject.lean_pref + lean_extra - subject.avoid_gain * prox, -0.25)
    reach = 0.93 * (b["upper_arm"] + b["forearm"]) + 0.9 * b["hand"]
    grid = np.linspace(-0.3, 1.1, 15)
    excess = np.stack(
        [
            np.maximum(
                *[
                    np.linalg.norm(hand_t[s] - tr[f"{s}_shoulder"], axis=-1) - reach
                    for s in ("l", "r")
                ]
            )
            for tr in (trunk(np.full(T, g)) for g in grid)
        ],
        -1,
    )  # (T, G)
    ok = excess <= 0
    first = np.where(ok.any(-1), ok.argmax(-1), len(grid) - 1)
    prev = np.maximum(first - 1, 0)
    e0, e1 = excess[np.arange(T), prev], excess[np.arange(T), first]
    frac = np.where((first > 0) & ok.any(-1), np.clip(e0 / np.maximum(e0 - e1, 1e-9), 0, 1), 1.0)
    need = grid[prev] + frac * (grid[first] - grid[prev])
    lean = np.maximum(base, need + 0.04)
    lean = maximum_filter1d(lean, int(0.3 * fps) | 1)
    lean = gaussian_filter1d(lean, 0.1 * fps)
    tr = trunk(lean)
    joints = np.zeros((T, len(JOINT_NAMES), 3))
    for name in ("pelvis", "spine", "chest", "neck"):
        joints[:, JOINT[name]] = tr[name]
    R_c = tr["R_c"]
    fwd_c, left_c = _rot(R_c, [1.0, 0.0, 0.0]), _rot(R_c, [0.0, 1.0, 0.0])

    # Arms.
    for s, sgn in (("l", 1.0), ("r", -1.0)):
        sh = tr[f"{s}_shoulder"]
        hand_dir = _unit(_unit(hand_t[s] - sh) + np.array([0.0, 0.0, -0.6]))
        wrist_goal = hand_t[s] - b["hand"] * hand_dir
        # Elbow: down and out; backwards for a hanging arm, less so for a forward reach.
        reach_fwd = np.sum(_unit(wrist_goal - sh) * fwd_c, -1, keepdims=True)
        pole = (
            -0.6 * UP
            + (0.05 + 0.25 * np.sin(subject.swivel)) * sgn * left_c
            + (0.9 * reach_fwd - 0.3) * fwd_c
        )
        elbow, wrist = two_bone_ik(sh, wrist_goal, b["upper_arm"], b["forearm"], pole)
        for name, val in (
            ("clavicle", tr[f"{s}_clavicle"]),
            ("shoulder", sh),
            ("elbow", elbow),
            ("wrist", wrist),
            ("hand", wrist + b["hand"] * hand_dir),
        ):
            joints[:, JOINT[f"{s}_{name}"]] = val

    # Head: yaw and pitch towards the gaze point, limited relative to the chest.
    gaze = (1 - w_gaze) * focus + w_gaze * robot_tip
    neck = tr["neck"]
    d = gaze - (neck + b["head"] * UP)
    chest_yaw = yaw + twist
    rel = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - chest_yaw)))
    head_yaw = chest_yaw + np.clip(rel, -1.2, 1.2)
    pitch = np.clip(np.arctan2(-d[:, 2], np.linalg.norm(d[:, :2], axis=-1)), -0.4, 1.1)
    head = neck + _rot(_rz(head_yaw) @ _ry(0.5 * pitch), [0.0, 0.0, b["head"]])
    joints[:, JOINT["head"]] = head
    joints[:, JOINT["head_top"]] = head + _rot(_rz(head_yaw) @ _ry(pitch), [0, 0, b["head_top"]])

    # Legs.
    fwd_p = _rot(tr["R_p"], [1.0, 0.0, 0.0])
    left_p = _rot(tr["R_p"], [0.0, 1.0, 0.0])
    beta = np.arcsin(np.clip((b["ankle_h"] - 0.015) / b["foot"], 0.0, 0.9))
    for s, sgn in (("l", 1.0), ("r", -1.0)):
        hip = tr[f"{s}_hip"]
        knee, ankle = two_bone_ik(
            hip, foot[s], b["thigh"], b["shank"], fwd_p + 0.15 * sgn * left_p
        )
        toe = ankle + _rot(
            _rz(yaw + 0.15 * sgn), [b["foot"] * np.cos(beta), 0.0, -b["foot"] * np.sin(beta)]
        )
        for name, val in (("hip", hip), ("knee", knee), ("ankle", ankle), ("foot", toe)):
            joints[:, JOINT[f"{s}_{name}"]] = val
    return joints
