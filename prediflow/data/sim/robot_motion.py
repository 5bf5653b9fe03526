"""The workstation layout and the robot's joint-space motion.

Robot moves are minimum-jerk in joint space between IK solutions of tool-tip task positions (the
gripper pointing down). A move's duration is the shortest one whose peak joint speed,
``1.875 |dq| / d`` for a minimum-jerk profile, stays within ``v_frac`` of the joint's velocity
limit, and at least ``min_dur``.

All positions are in the robot-base frame (z up, metres). The robot stands on the table top
(z = 0) and the person on the floor at ``floor_z``. Everything the robot fetches or drops lies on
the person's dominant side (``side`` = +1 right-handed: +y, because the person faces -x), so the
arm never sweeps across the person's body; the station is mirrored for left-handers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prediflow.data.robot import RobotModel
from prediflow.data.sim.signals import Track


@dataclass(frozen=True)
class Layout:
    """Positions of the shared workstation (mirrored in y by ``side``)."""

    side: int = 1
    floor_z: float = -0.85
    table_edge_x: float = 0.80

    def mirror(self, p: tuple[float, float, float]) -> np.ndarray:
        """Mirror a right-handed position for this side."""
        return np.array([p[0], self.side * p[1], p[2]])

    @property
    def home(self) -> np.ndarray:
        """Robot waiting pose of the tool tip, outside the shared space."""
        return self.mirror((0.10, 0.40, 0.42))

    @property
    def bin_drop(self) -> np.ndarray:
        """Tool tip above the recycling bin."""
        return self.mirror((-0.12, 0.52, 0.30))

    @property
    def rack(self) -> np.ndarray:
        """Tool tip at the screwdriver in the tool rack."""
        return self.mirror((-0.38, 0.30, 0.07))

    @property
    def rack_above(self) -> np.ndarray:
        """Tool tip above the tool rack."""
        return self.rack + np.array([0.0, 0.0, 0.15])

    @property
    def tray(self) -> np.ndarray:
        """The person's screw tray, on the non-dominant side."""
        return self.mirror((0.70, -0.36, 0.03))

    def sample_handover(self, rng: np.random.Generator) -> np.ndarray:
        """A handover tool-tip position beside the case on the dominant side."""
        return self.mirror(
            (rng.uniform(0.60, 0.70), rng.uniform(0.27, 0.37), rng.uniform(0.2, 0.34))
        )

    def robot_seed(self) -> np.ndarray:
        """IK seed: elbow up, wrist down, arm turned towards the person's dominant side."""
        return np.array([np.pi + self.side * 0.87, -1.5, 2.0, -2.1, -np.pi / 2, 0.0])


def solve_targets(robot: RobotModel, targets: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """IK for all task positions of a trial in one batch, unwrapped to the seed's branch.

    Args:
        robot: the robot model.
        targets: (N, 3) tool-tip positions.
        seed: (Q,) seed configuration.

    Returns:
        (N, Q) joint angles; each angle is the 2 pi-equivalent closest to the seed that lies
        within the joint limits.
    """
    q = robot.ik(targets, seed)
    wrapped = seed + np.angle(np.exp(1j * (q - seed)))  # nearest to the seed
    ok = (wrapped >= robot.q_low) & (wrapped <= robot.q_high)
    return np.where(ok, wrapped, q)


class RobotScript:
    """The robot's joint trajectory as minimum-jerk moves between solved task configurations.

    Args:
        q_targets: (N, Q) configurations of the task positions.
        tips: (N, 3) the task positions (tool tip).
        v_max: (Q,) joint velocity limits (rad/s).
        start: index of the initial configuration.
        v_frac: fraction of the velocity limit used at peak (collaborative speed).
        min_dur: shortest move in seconds.
    """

    def __init__(
        self,
        q_targets: np.ndarray,
        tips: np.ndarray,
        v_max: np.ndarray,
        start: int,
        v_frac: float = 0.35,
        min_dur: float = 0.6,
    ):
        self.q_targets, self.tips = q_targets, tips
        self.v_max, self.v_frac, self.min_dur = v_max, v_frac, min_dur
        self.track = Track(q_targets[start])
        self.cur = start
        self.log: list[tuple[float, float, int]] = []  # (t0, t1, target index)

    def duration(self, idx: int, speed: float = 1.0) -> float:
        """Duration of a move from the current configuration to target ``idx``."""
        dq = np.abs(self.q_targets[idx] - self.q_targets[self.cur])
        return max(
            self.min_dur / speed, float(np.max(1.875 * dq / (self.v_frac * speed * self.v_max)))
        )

    def move(self, idx: int, t0: float, speed: float = 1.0) -> float:
        """Move to target ``idx`` starting at ``t0``; return the arrival time."""
        dur = self.duration(idx, speed)
        self.track.move(t0, dur, self.q_targets[idx])
        self.log.append((t0, t0 + dur, idx))
        self.cur = idx
        return t0 + dur

    @property
    def tip(self) -> np.ndarray:
        """Tool-tip position of the current target."""
        return self.tips[self.cur]

    def render(self, n_frames: int, fps: float) -> np.ndarray:
        """(T, Q) joint angles for every frame."""
        return self.track.render(n_frames, fps)
