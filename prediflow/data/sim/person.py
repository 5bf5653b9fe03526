"""The person's side of the schedule: their clock, movements and dexterous task steps."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from prediflow.data.sim.human import HumanScript
from prediflow.data.sim.plan import Component
from prediflow.data.sim.robot_motion import Layout
from prediflow.data.sim.skeleton import Subject
from prediflow.data.sim.timeline import Timeline


class Interruption(Protocol):
    """A robot move the person reacts to mid-step (:class:`~.shared_zone.SharedZone`)."""

    def pending(self) -> bool:
        """Whether a robot move is on its way that the person has not reacted to yet."""

    def due(self, t: float) -> bool:
        """Whether the person reacts before ``t``."""

    def reaction_time(self) -> float:
        """When the person reacts."""

    def pause(self, non_goal: np.ndarray | None) -> float:
        """Play the reaction out; return when the person is back in position."""


class Person:
    """The person's clock and motion primitives, and the steps they do on their own.

    Args:
        subject: the person.
        layout: the workstation.
        timeline: where the person's steps are labelled.
        rng: the trial's random generator (shared with the robot: draws interleave).

    Attributes:
        human: the person's motion script (hands, gaze, lean, stance).
        center: (2,) current stance position on the floor.
        ready: (3,) the dominant hand's working pose above the case.
        th: the person's clock: free from this time on.
    """

    def __init__(
        self, subject: Subject, layout: Layout, timeline: Timeline, rng: np.random.Generator
    ):
        self.sub, self.lay, self.timeline, self.rng = subject, layout, timeline, rng
        self.dom = "r" if subject.handed > 0 else "l"
        self.non = "l" if self.dom == "r" else "r"
        self.center = np.array([subject.stance_x, rng.uniform(-0.04, 0.04)])
        self.human = HumanScript.start(
            subject,
            self.center,
            layout.floor_z,
            {h: self.rest_point(h) for h in ("l", "r")},
            np.array([0.5, 0.0, 0.1]),
        )
        self.ready = layout.mirror((0.66, 0.08, 0.26))
        self.th = 0.0

    # ----------------------------------------------------------------------------- helpers
    def rest_point(self, hand: str) -> np.ndarray:
        """Hand resting on the table edge in front of the body (left hand at -y)."""
        sgn = -1.0 if hand == "l" else 1.0
        c = self.center
        return np.array([c[0] - 0.22, c[1] + sgn * 0.2, 0.04])

    def delay(self, lo: float = 0.3, hi: float = 0.8) -> float:
        """A reaction delay drawn around the subject's mean."""
        return float(np.clip(self.rng.normal(self.sub.delay, 0.12), lo, hi))

    def dur(self, base: float) -> float:
        """A human duration scaled by the subject's speed, with trial-to-trial variation."""
        return base * self.sub.speed * self.rng.uniform(0.85, 1.15)

    def reach_dur(self, hand: str, p: np.ndarray) -> float:
        """A natural duration for a reach of ``hand`` from its current goal to ``p``."""
        dist = float(np.linalg.norm(p - self.human.hand[hand].last))
        return float(np.clip(self.dur(0.35 + 0.9 * dist), 0.35, 1.8))

    def reach(
        self, hand: str, p: np.ndarray, t0: float, dur: float | None = None, look: bool = True
    ) -> float:
        """Minimum-jerk reach of ``hand`` to ``p`` with a curved path; gaze leads the hand."""
        start = self.human.hand[hand].last
        dist = float(np.linalg.norm(p - start))
        if dur is None:
            dur = self.reach_dur(hand, p)
        d = (p - start) / max(dist, 1e-6)
        up = np.array([0.0, 0.0, 1.0]) + self.rng.normal(0, 0.3, 3)
        side = up - np.dot(up, d) * d
        bump = side / max(np.linalg.norm(side), 1e-6) * self.sub.curvature * dist
        bump *= self.rng.uniform(0.5, 1.5)
        self.human.hand[hand].move(t0, dur, p, bump=bump)
        if look:
            self.look(p, t0 - 0.1)
        return t0 + dur

    def look(self, p: np.ndarray, t0: float, robot: bool = False) -> None:
        """Turn the gaze to a point, or to the robot's tool tip when ``robot``."""
        if robot:
            self.human.gaze_robot.move(t0, 0.35, 1.0)
        else:
            self.human.gaze_robot.move(t0, 0.35, 0.0)
            self.human.focus.move(t0, 0.3, p)

    def notice(self, ts: float, ta: float) -> float:
        """When the person notices a robot move on ``[ts, ta]``: once it is well under way."""
        return ts + self.rng.uniform(0.3, 0.6) * (ta - ts)

    def grasp_offset(self) -> np.ndarray:
        """Where the hand centre sits relative to the gripper tip in a handover (person's side)."""
        return np.array([0.025, 0.0, -0.01]) + self.rng.normal(0, 0.004, 3)

    # ------------------------------------------------------------------------------ waiting
    def wait_robot(self, t_release: float, reason: str) -> None:
        """The person waits until the robot releases them at ``t_release`` (+ a reaction delay).

        ``t_release`` is when the robot starts its retreat from the bin; the person re-engages
        (:meth:`resume`) once they see it go, so the robot's motion times the person's restart.
        """
        self.wait_until(t_release + self.delay(), reason, resume=True)

    def wait_until(self, t_go: float, reason: str, resume: bool = False) -> None:
        """The person waits (hands at rest, watching the robot) until ``t_go``."""
        if t_go <= self.th + 0.2:
            return
        t0 = self.th
        self.reach(self.dom, self.rest_point(self.dom) + [0.0, 0.0, 0.02], t0, look=False)
        self.reach(self.non, self.rest_point(self.non), t0 + 0.1, look=False)
        self.look(None, t0 + 0.2, robot=True)
        self.timeline.label(t0, t_go, "wait", "robot")
        self.human.meta.setdefault("waits", []).append(reason)
        self.th = self.resume(t_go) if resume else t_go

    def resume(self, t_go: float) -> float:
        """Re-engage after a wait: both hands come up to the case, the gaze returns to it.

        Returns:
            When the next step may start (the hands are most of the way up; moves blend).
        """
        d = self.dur(0.55)
        self.reach(self.dom, self.ready, t_go, d)
        self.reach(self.non, self.lay.mirror((0.76, -0.14, 0.2)), t_go + 0.05, d, look=False)
        return t_go + 0.7 * d

    # ------------------------------------------------------------------------------- steps
    def idle(self, dur: float) -> None:
        """Stand still with both hands resting."""
        t0 = self.th
        for h in ("l", "r"):
            self.reach(h, self.rest_point(h), t0, look=False)
        self.look(np.array([0.5, 0.0, 0.1]) + self.rng.normal(0, 0.05, 3), t0)
        self.th = t0 + dur

    def shift_stance(self) -> None:
        """A weight shift or a small step (the person rearranges their stance)."""
        home = np.array([self.sub.stance_x, 0.0])
        new = home + self.rng.normal(0, [0.03, 0.05])
        t0 = self.th
        self.human.step_to(t0, new, self.dur(0.9))
        self.center = new

    def aside(self, comp: Component) -> None:
        """The person puts a part on the table (no robot involved)."""
        p = self.lay.mirror((0.72, -0.33, 0.06))
        t = self.reach(self.dom, p, self.th)
        t = self.reach(self.dom, self.ready, t + self.dur(0.3))
        self.timeline.label(self.th, t, "manipulate")
        self.th = t

    def work(self, comp: Component, zone: Interruption) -> None:
        """The person's dexterous steps on one component.

        A pending robot pick (``zone``; see :meth:`~.shared_zone.SharedZone.pick` in parallel
        mode) interrupts the steps at its reaction time wherever they are (mid-reach or
        mid-unscrewing): the person retracts, waits for the robot to leave the case and then
        takes up the interrupted step again.
        """
        t0 = self.th
        steady = self.rng.uniform() < 0.6
        non_goal = self.lay.mirror((0.70, -0.14, 0.21)) if steady else self.rest_point(self.non)
        self.reach(self.non, non_goal, t0, look=False)
        t = t0
        for pattern, p in comp.ops:
            offset, pre = {
                "screw": ((0.02, 0.0, 0.12), 0.15),  # hand on the screwdriver handle
                "unplug": ((0.02, 0.0, 0.03), 0.15),
                "latch": ((0.01, 0.0, 0.03), 0.1),
                "lift": ((0.0, 0.0, 0.0), 0.2),
            }[pattern]
            hp = p + np.array(offset)
            t = self.approach(hp, t + self.dur(pre), non_goal, zone)
            h = self.human.hand[self.dom]
            if pattern == "lift":
                t = h.move(t, self.dur(0.6), p + [0.03, 0.0, 0.06])
                continue
            if pattern == "screw":
                d, freq = self.dur(2.2), self.rng.uniform(1.5, 2.5)
                amp = self.rng.uniform(0.004, 0.01)
                u, v = np.array([amp, 0, 0]), np.array([0, amp, 0.002])
            elif pattern == "unplug":
                d, freq = self.dur(1.3), 1.3
                amp = self.rng.uniform(0.008, 0.02)
                u, v = np.array([0, 0, amp]), np.array([0.3 * amp, 0, 0])
            else:  # latch
                d, freq = self.dur(0.8), 2.0
                u, v = np.array([0, 0, -0.008]), np.zeros(3)
            if zone.due(t + d):  # the robot comes while the hand is busy: stop, retract, resume
                t_i = max(zone.reaction_time(), t)
                h.oscillate(t, t_i, u, v, freq)
                rest = max(t + d - t_i, 0.6)
                t = self.approach(hp, zone.pause(non_goal), non_goal, zone)
                d = rest
            h.oscillate(t, t + d, u, v, freq)
            if pattern == "screw":
                t = h.move(t + d - 0.3, 0.3, hp + [0, 0, 0.01])
            elif pattern == "unplug":
                t = h.move(t + d, self.dur(0.35), hp + [0.04, 0, 0.05])
            else:
                t += d
        if any(pt == "screw" for pt, _ in comp.ops) and self.rng.uniform() < 0.5:
            t = self.approach(self.lay.tray, t, non_goal, zone, self.non)  # screws in the tray
            t = self.reach(self.non, non_goal, t + 0.2, look=False)
        self.timeline.label(t0, t, "manipulate")
        self.th = t
        if zone.pending():  # done before the robot came: hold still, then retract
            self.th = zone.pause(None)

    def approach(
        self,
        p: np.ndarray,
        t0: float,
        non_goal: np.ndarray,
        zone: Interruption,
        hand: str | None = None,
    ) -> float:
        """Reach to a work point; a pending robot pick interrupts it (before or mid-reach)."""
        hand = hand or self.dom
        if zone.due(t0):
            t0 = zone.pause(non_goal)
        dur = self.reach_dur(hand, p)
        if zone.due(t0 + dur):  # the retraction blends into the reach
            self.reach(hand, p, t0, dur)
            t0 = zone.pause(non_goal)
            dur = self.reach_dur(hand, p)
        return self.reach(hand, p, t0, dur)
