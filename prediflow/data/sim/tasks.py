"""Disassembly scripts and the two-agent event scheduler.

Pass 1 (:func:`plan_disassembly`) draws a random disassembly sequence of one desktop PC: which
components it has, their order (side panel first, motherboard last, cooler before motherboard),
the fastening operations (screws need the screwdriver, connectors are unplugged, latches pressed)
and how each part leaves the case (robot pick with the person stepping back or holding the case,
human-to-robot handover, or put aside). All robot task positions are known after this pass, so
their IK is solved in one batch.

Pass 2 (:class:`Scheduler`) lays the steps out in time with one clock per agent and the causal
couplings of the study:

* ``handover_r2h`` (robot-initiated): the robot fetches the screwdriver and starts towards a
  handover pose; the person starts reaching towards that pose a reaction delay (0.3-0.8 s) later.
* ``handover_h2r``: robot-initiated (the robot comes for the part; the person reaches after a
  delay) or human-initiated (the person offers the part; the robot reacts). ``meta['segments']``
  records the initiator of every interaction.
* ``avoid`` (robot-initiated): the robot enters the shared space to pick a released part; the
  person retracts the hands, leans back and sometimes steps back after a delay, and returns a delay
  after the robot has left.
* ``assist`` (robot-initiated): as ``avoid``, but the person holds the case with the non-dominant
  hand while the robot pulls.
* ``wait`` (robot-initiated release): the person waits for the robot (the tool, or the end of a
  placement) and resumes a delay after the robot releases the part over the bin.
* ``manipulate`` (human): unscrewing, unplugging, pressing latches, lifting parts.
* ``idle``: everything else.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from prediflow.data.sim.human import HumanScript
from prediflow.data.sim.robot_motion import Layout, RobotScript
from prediflow.data.sim.skeleton import Subject

EVENT_NAMES = ("idle", "manipulate", "wait", "avoid", "assist", "handover_h2r", "handover_r2h")
# Painting order: a later (more interactive) label overrides an earlier one on shared frames.
_PRIORITY = {name: i for i, name in enumerate(EVENT_NAMES)}
INTERACTIVE = ("wait", "avoid", "assist", "handover_h2r", "handover_r2h")


@dataclass
class Component:
    """One part of the PC: where it is, how it is fastened and how it leaves the case."""

    name: str
    pos: np.ndarray
    ops: list[tuple[str, np.ndarray]]  # (pattern in {screw, unplug, latch, lift}, point)
    removal: str  # pick_avoid | pick_assist | h2r | aside
    hover: int = -1  # robot target indices (picks)
    grasp: int = -1
    handover: int = -1  # robot target index (h2r)


@dataclass
class Plan:
    """Pass-1 output: the component sequence and every robot task position."""

    components: list[Component]
    targets: list[np.ndarray] = field(default_factory=list)
    names: dict[str, int] = field(default_factory=dict)

    def add(self, p: np.ndarray, name: str | None = None) -> int:
        """Register a tool-tip task position; return its index."""
        self.targets.append(np.asarray(p, dtype=float))
        if name is not None:
            self.names[name] = len(self.targets) - 1
        return len(self.targets) - 1


def plan_disassembly(rng: np.random.Generator, layout: Layout, subject: Subject) -> Plan:
    """Draw one PC and its disassembly sequence.

    Args:
        rng: random generator.
        layout: workstation (mirrored for the subject's handedness).
        subject: the person (habits change the removal modes).

    Returns:
        The plan, with the fixed robot targets ``home``, ``rack``, ``rack_above``, ``bin``
        registered first.
    """
    m = layout.mirror
    u = rng.uniform

    def screws(center, n, spread=0.05, z=None):
        pts = []
        for k in range(n):
            a = 2 * np.pi * k / n + u(-0.3, 0.3)
            p = np.array(center, float) + [spread * np.cos(a), spread * np.sin(a), 0.0]
            if z is not None:
                p[2] = z
            pts.append(("screw", p))
        return pts

    def pick_mode(heavy: bool) -> str:
        p = subject.p_assist + (0.2 if heavy else -0.2)
        return "pick_assist" if u() < p else "pick_avoid"

    comps: list[Component] = []
    panel_y = u(-0.15, 0.15, size=int(rng.integers(2, 5)))
    comps.append(
        Component(
            "side_panel",
            m((0.52, 0.0, 0.21)),
            [("screw", m((0.35, y, 0.2))) for y in panel_y] + [("lift", m((0.62, 0.0, 0.22)))],
            ["h2r", "pick_avoid", "aside"][int(np.searchsorted([0.45, 0.8], u()))],
        )
    )
    middle: list[Component] = []
    for k in range(int(rng.integers(2, 5))):
        y = -0.02 + 0.012 * k
        middle.append(
            Component(
                f"ram_{k}",
                m((0.47, y, 0.11)),
                [("latch", m((0.41, y, 0.12))), ("latch", m((0.53, y, 0.12)))],
                "h2r" if u() < 0.4 else pick_mode(False),
            )
        )
    middle.append(
        Component(
            "gpu",
            m((0.50, 0.12, 0.12)),
            screws((0.35, 0.12, 0.16), int(rng.integers(1, 3)), 0.02)
            + [("unplug", m((0.56, 0.16, 0.15))), ("latch", m((0.60, 0.08, 0.10)))],
            pick_mode(True),
        )
    )
    for k in range(int(rng.integers(0, 3))):
        y = 0.17 - 0.025 * k
        middle.append(
            Component(
                f"card_{k}",
                m((0.50, y, 0.10)),
                screws((0.35, y, 0.15), 1, 0.01),
                "h2r" if u() < 0.5 else pick_mode(False),
            )
        )
    for k in range(int(rng.integers(1, 3))):
        p = (0.63, -0.08 - 0.06 * k, 0.08)
        middle.append(
            Component(
                f"drive_{k}",
                m(p),
                [("unplug", m((0.58, p[1], 0.09))), ("unplug", m((0.58, p[1] + 0.02, 0.09)))]
                + [("screw", m((0.66 + u(-0.02, 0.02), p[1] + d, 0.12))) for d in (-0.03, 0.03)],
                "h2r" if u() < 0.45 else pick_mode(True),
            )
        )
    for k in range(int(rng.integers(1, 4))):
        c = [(0.37, -0.06, 0.12), (0.67, 0.05, 0.13), (0.67, 0.14, 0.13)][k]
        middle.append(
            Component(
                f"fan_{k}",
                m(c),
                [("unplug", m((0.47, c[1] * 0.5, 0.08)))]
                + [(pt, m(p)) for pt, p in screws(c, 4, 0.045)],
                "h2r" if u() < 0.45 else pick_mode(False),
            )
        )
    for k in range(int(rng.integers(2, 6))):
        a = m((u(0.4, 0.65), u(-0.18, 0.18), 0.09))
        b = m((u(0.4, 0.65), u(-0.18, 0.18), 0.09))
        middle.append(
            Component(
                f"cable_{k}",
                (a + b) / 2,
                [("unplug", a), ("unplug", b)],
                "h2r" if u() < 0.4 else "pick_avoid",
            )
        )
    middle.append(
        Component(
            "psu",
            m((0.40, -0.15, 0.10)),
            [(pt, m(p)) for pt, p in screws((0.345, -0.15, 0.11), 4, 0.05, z=None)]
            + [("unplug", m((0.55, -0.12, 0.09))), ("unplug", m((0.45, -0.05, 0.12)))],
            pick_mode(True),
        )
    )
    order = rng.permutation(len(middle))
    cooler = Component(
        "cpu_cooler",
        m((0.45, 0.04, 0.14)),
        [(pt, m(p)) for pt, p in screws((0.45, 0.04, 0.15), 4, 0.04)],
        pick_mode(True),
    )
    board = Component(
        "motherboard",
        m((0.50, 0.0, 0.04)),
        [(pt, m(p)) for pt, p in screws((0.50, 0.0, 0.05), int(rng.integers(4, 7)), 0.12)],
        pick_mode(True),
    )
    seq = [middle[i] for i in order]
    seq.insert(int(rng.integers(len(seq) // 2, len(seq) + 1)), cooler)
    comps += seq + [board]

    plan = Plan(comps)
    plan.add(layout.home, "home")
    plan.add(layout.rack, "rack")
    plan.add(layout.rack_above, "rack_above")
    plan.add(layout.bin_drop, "bin")
    plan.names["handover_tool"] = plan.add(layout.sample_handover(rng))
    for c in comps:
        if c.removal.startswith("pick"):
            c.grasp = plan.add(c.pos + np.array([0.0, 0.0, 0.01]))
            c.hover = plan.add(c.pos + np.array([0.0, 0.0, 0.17]))
        elif c.removal == "h2r":
            c.handover = plan.add(layout.sample_handover(rng))
    # Extra handover poses for returning and re-fetching the screwdriver.
    for k in range(12):
        plan.names[f"tool_{k}"] = plan.add(layout.sample_handover(rng))
    return plan


class Scheduler:
    """Lay a plan out in time for one person and the robot.

    Args:
        subject: the person.
        layout: the workstation.
        plan: pass-1 output.
        robot: the robot script (its targets are ``plan.targets``).
        rng: random generator.
    """

    def __init__(
        self,
        subject: Subject,
        layout: Layout,
        plan: Plan,
        robot: RobotScript,
        rng: np.random.Generator,
    ):
        self.sub, self.lay, self.plan, self.robot, self.rng = subject, layout, plan, robot, rng
        self.dom = "r" if subject.handed > 0 else "l"
        self.non = "l" if self.dom == "r" else "r"
        s = layout.side
        self.center = np.array([subject.stance_x, rng.uniform(-0.04, 0.04)])
        self.human = HumanScript.start(
            subject,
            self.center,
            layout.floor_z,
            {h: self.rest_point(h) for h in ("l", "r")},
            np.array([0.5, 0.0, 0.1]),
        )
        self.ready = layout.mirror((0.66, 0.08, 0.26))
        self.th = 0.0  # the person's clock: free from this time on
        self.tr = 0.0  # the robot's clock
        self.has_tool = False
        self.tool_k = 0
        self.segments: list[dict] = []
        self.pending: dict | None = None  # a robot pick the person has not reacted to yet
        self.labels: list[tuple[float, float, str]] = []
        self._s = s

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

    def label(self, t0: float, t1: float, name: str, initiator: str | None = None) -> None:
        """Mark ``[t0, t1)`` with an event; interactions are also logged with their initiator."""
        if t1 <= t0:
            return
        self.labels.append((t0, t1, name))
        if initiator is not None:
            self.segments.append(
                {"label": name, "t0": round(t0, 3), "t1": round(t1, 3), "initiator": initiator}
            )

    def notice(self, ts: float, ta: float) -> float:
        """When the person notices a robot move on ``[ts, ta]``: once it is well under way."""
        return ts + self.rng.uniform(0.3, 0.6) * (ta - ts)

    def rmove(self, name_or_idx: str | int, t0: float, speed: float = 1.0) -> float:
        """Robot move to a named or indexed task position; returns the arrival time."""
        idx = self.plan.names[name_or_idx] if isinstance(name_or_idx, str) else name_or_idx
        return self.robot.move(idx, t0, speed * self.rng.uniform(0.9, 1.1))

    def grasp_offset(self) -> np.ndarray:
        """Where the hand centre sits relative to the gripper tip in a handover (person's side)."""
        return np.array([0.025, 0.0, -0.01]) + self.rng.normal(0, 0.004, 3)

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
        self.label(t0, t_go, "wait", "robot")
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

    def r2h_tool(self) -> None:
        """The robot fetches the screwdriver and hands it over (robot-initiated)."""
        t = self.rmove("rack_above", self.tr)
        t = self.rmove("rack", t, 0.6)
        t = self.rmove("rack_above", t + 0.4, 0.6)  # gripper closes on the tool
        self._robot_to_person(
            t,
            self.plan.names[f"tool_{self.tool_k % 12}"],
            "handover_r2h",
            initiator="robot",
            dest="home",
        )
        self.tool_k += 1
        self.has_tool = True

    def _robot_to_person(
        self, t_ready: float, hp: int, label: str, initiator: str, dest: str
    ) -> None:
        """Robot-led handover at pose ``hp``; the person reaches once the robot is under way."""
        speed = self.rng.uniform(0.9, 1.1)
        lead = self.rng.uniform(0.3, 0.6) * self.robot.duration(hp, speed) + self.delay()
        ts = max(t_ready, self.th - lead)
        t_react = ts + lead  # a delay after the person sees the robot well under way
        self.wait_until(t_react, "handover")  # nothing to do until the robot comes
        ta = self.robot.move(hp, ts, speed)
        tip = self.plan.targets[hp]
        self.look(None, t_react - 0.15, robot=True)
        d_h = float(np.clip(ta - t_react + self.rng.uniform(-0.15, 0.25), 0.5, 1.8))
        t_hand = self.reach(self.dom, tip + self.grasp_offset(), t_react, d_h, look=False)
        self._exchange(max(ta, t_hand), label, initiator, t_react, dest)

    def _exchange(self, t_meet: float, label: str, initiator: str, t0: float, dest: str) -> None:
        """Hand and gripper meet at ``t_meet``: grasp, release and part ways.

        Receiving the tool (r2h), the person pulls it out of the opened gripper and the robot
        leaves after them. Giving a part (h2r), the robot closes the gripper and pulls away, and
        the person lets go and withdraws a reaction (0.2-0.5 s) after feeling the pull.
        """
        t_rel = t_meet + self.dur(0.45)
        if label == "handover_h2r":
            t_pull = t_rel + self.rng.uniform(0.05, 0.2)
            self._robot_leave(t_pull, dest)
            t_back = t_pull + self.delay(0.2, 0.5)
        else:
            self._robot_leave(t_rel + self.rng.uniform(0.05, 0.2), dest)
            t_back = t_rel + self.rng.uniform(0.0, 0.15)
        self.label(t0, max(t_rel + 0.45, t_back + 0.2), label, initiator)
        self.th = self.reach(self.dom, self.ready, t_back)

    def _robot_leave(self, t0: float, dest: str) -> None:
        """After a handover: to the bin (part) or the rack (tool), then home."""
        if dest == "bin":
            t = self.rmove("bin", t0)
            self.t_drop = t + 0.3
            self.tr = self.rmove("home", self.t_drop)
        elif dest == "rack":
            t = self.rmove("rack_above", t0)
            t = self.rmove("rack", t, 0.6)
            t = self.rmove("rack_above", t + 0.3, 0.6)
            self.t_drop = t
            self.tr = self.rmove("home", t)
        else:
            self.t_drop = t0
            self.tr = self.rmove("home", t0)

    def h2r(self, hp: int, dest: str) -> None:
        """The person hands a part (or the tool) to the robot."""
        hold = self.ready + self.lay.mirror((0.02, 0.04, 0.0))
        self.th = self.reach(self.dom, hold, self.th)
        if self.rng.uniform() < self.sub.p_offer:  # human-initiated: offer, the robot reacts
            # The person holds the part out towards the robot's side; the robot picks a pose
            # near it and the person's hand meets the gripper there once they see where it goes.
            tip = self.plan.targets[hp]
            t0 = self.th + self.dur(0.2)
            offer = self.lay.mirror((0.70, 0.24, 0.25)) + self.rng.normal(0, 0.015, 3)
            t_off = self.reach(self.dom, offer, t0)
            self.look(None, t0 + 0.3, robot=True)
            ts = max(self.tr, t0 + self.delay(0.3, 0.6))
            ta = self.rmove(hp, ts)
            t_react = max(self.notice(ts, ta) + self.delay(), t_off - 0.1)
            d_h = float(np.clip(ta - t_react + self.rng.uniform(-0.1, 0.2), 0.4, 1.4))
            t_hand = self.reach(self.dom, tip + self.grasp_offset(), t_react, d_h, look=False)
            self._exchange(max(ta, t_hand), "handover_h2r", "human", t0, dest)
        else:  # robot-initiated: it comes once it sees the part is free
            t_ready = max(self.tr, self.th + self.rng.uniform(0.2, 1.0))
            self._robot_to_person(t_ready, hp, "handover_h2r", "robot", dest)

    def work(self, comp: Component) -> None:
        """The person's dexterous steps on one component.

        A pending robot pick (:meth:`pick` in parallel mode) interrupts the steps at its reaction
        time wherever they are (mid-reach or mid-unscrewing): the person retracts, waits for the
        robot to leave the case and then takes up the interrupted step again.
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
            t = self._approach(hp, t + self.dur(pre), non_goal)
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
            if self._due(t + d):  # the robot comes while the hand is busy: stop, retract, resume
                t_i = max(self.pending["t_react"], t)
                h.oscillate(t, t_i, u, v, freq)
                rest = max(t + d - t_i, 0.6)
                t = self._approach(hp, self._pause(non_goal), non_goal)
                d = rest
            h.oscillate(t, t + d, u, v, freq)
            if pattern == "screw":
                t = h.move(t + d - 0.3, 0.3, hp + [0, 0, 0.01])
            elif pattern == "unplug":
                t = h.move(t + d, self.dur(0.35), hp + [0.04, 0, 0.05])
            else:
                t += d
        if any(pt == "screw" for pt, _ in comp.ops) and self.rng.uniform() < 0.5:
            t = self._approach(self.lay.tray, t, non_goal, self.non)  # screws in the tray
            t = self.reach(self.non, non_goal, t + 0.2, look=False)
        self.label(t0, t, "manipulate")
        self.th = t
        if self.pending is not None:  # done before the robot came: hold still, then retract
            self.th = self._pause(None)

    def _due(self, t: float) -> bool:
        """Whether a pending robot pick makes the person react before ``t``."""
        return self.pending is not None and self.pending["t_react"] < t

    def _approach(
        self, p: np.ndarray, t0: float, non_goal: np.ndarray, hand: str | None = None
    ) -> float:
        """Reach to a work point; a pending robot pick interrupts it (before or mid-reach)."""
        hand = hand or self.dom
        if self._due(t0):
            t0 = self._pause(non_goal)
        dur = self.reach_dur(hand, p)
        if self._due(t0 + dur):  # the retraction blends into the reach
            self.reach(hand, p, t0, dur)
            t0 = self._pause(non_goal)
            dur = self.reach_dur(hand, p)
        return self.reach(hand, p, t0, dur)

    def _pause(self, non_goal: np.ndarray | None) -> float:
        """React to the pending robot pick: retract, lean away, maybe step back, come back.

        Returns:
            When the person is back in position (the hands are at rest, about to return).
        """
        pk, self.pending = self.pending, None
        t_react, t_ret, t_back = pk["t_react"], pk["t_ret"], pk["t_back"]
        self.look(None, t_react, robot=True)
        for k, h in enumerate((self.dom, self.non)):
            away = self.rest_point(h) + [0.03, 0.0, 0.05] + pk["away"]
            self.reach(h, away, t_react + 0.05 * k, t_ret, look=False)
        self.human.lean.move(t_react, self.dur(0.7), -pk["lean"])
        if pk["step"] > 0:
            self.human.step_to(t_react + 0.1, self.center + [pk["step"], 0.0], self.dur(0.8))
        self.human.lean.move(t_back, self.dur(0.6), 0.0)
        if pk["step"] > 0:
            self.human.step_to(t_back, self.center, self.dur(0.8))
        self.label(t_react, t_back + 0.3, "avoid", "robot")
        if non_goal is not None:
            self.reach(self.non, non_goal, t_back + 0.1)
        return t_back

    def pick(self, comp: Component, assist: bool, parallel: bool = False) -> None:
        """The robot enters the shared space and removes a released part.

        With ``parallel`` (avoid only) the person goes on with the next component and the robot
        comes when it decides to (independently of what the person does); the reaction is then
        played out by :meth:`work`. Otherwise the person stays by the part until they react.
        """
        ts = max(self.tr, self.th + self.rng.uniform(*((0.3, 3.0) if parallel else (0.2, 1.6))))
        t_hover = self.rmove(comp.hover, ts)
        t_react = self.notice(ts, t_hover) + self.delay(0.2, 0.6)
        t_ret = self.dur(0.6)
        t_clear = t_react + t_ret
        t_desc = max(t_hover, t_clear + 0.1)
        t = self.rmove(comp.grasp, t_desc, 0.4)
        t = self.rmove(comp.hover, t + 0.4, 0.3 if assist else 0.45)  # pull the part out
        t_bin = self.rmove("bin", t)
        t_exit = t + 0.35 * (t_bin - t)
        self.t_drop = t_bin + 0.3
        self.tr = self.rmove("home", self.t_drop)
        t_back = t_exit + self.delay()
        if not assist:
            self.pending = {"t_react": t_react, "t_ret": t_ret, "t_back": t_back}
            self.pending.update(self.avoidance(comp.pos))
            if not parallel:
                near = comp.pos + np.array([0.06, 0.0, 0.09]) + self.rng.normal(0, 0.015, 3)
                self.reach(self.dom, near, self.th)  # hand stays by the released part
                self.label(self.th, t_react, "manipulate")
                self.th = self._pause(None)
                self.look(self.ready, self.th)
            return
        # Assist: the person stays by the part, then holds the case while the robot pulls.
        near = comp.pos + np.array([0.06, 0.0, 0.09]) + self.rng.normal(0, 0.015, 3)
        self.reach(self.dom, near, self.th)
        self.label(self.th, t_react, "manipulate")
        self.look(None, t_react, robot=True)
        hold = (
            self.lay.mirror((0.71, -0.16, 0.21))
            if self.rng.uniform() < 0.6
            else self.lay.mirror((0.56, -0.24, 0.21))
        )
        self.reach(self.non, hold, t_react, t_ret, look=False)
        rest = self.rest_point(self.dom) + [0.0, 0.0, 0.1]
        self.reach(self.dom, rest, t_react + 0.05, t_ret, look=False)
        self.label(t_react, t_back + 0.3, "assist", "robot")
        self.th = t_back
        self.look(self.ready, t_back)

    def avoidance(self, target: np.ndarray) -> dict:
        """How the person makes room for a robot coming to ``target`` (3,) in the case.

        The closer the robot's target is to the person (larger x), the further they lean back
        and the likelier they step back; the hands retract away from the target's side. Which
        part the robot goes for shows in its heading, so its motion predicts the avoidance.

        Returns:
            ``{"lean": rad, "step": m (0: no step), "away": (3,) hand offset}``.
        """
        close = float(np.clip((target[0] - 0.35) / 0.3, 0.0, 1.0))
        lateral = float(np.tanh((target[1] - self.center[1]) / 0.1))
        step = self.rng.uniform() < 0.1 + 0.4 * close
        return {
            "lean": self.rng.uniform(0.07, 0.14) + 0.1 * close,
            "step": self.rng.uniform(0.06, 0.1) if step else 0.0,
            "away": np.array([0.04 * close, -0.07 * lateral, 0.0]),
        }

    def aside(self, comp: Component) -> None:
        """The person puts a part on the table (no robot involved)."""
        p = self.lay.mirror((0.72, -0.33, 0.06))
        t = self.reach(self.dom, p, self.th)
        t = self.reach(self.dom, self.ready, t + self.dur(0.3))
        self.label(self.th, t, "manipulate")
        self.th = t

    # -------------------------------------------------------------------------------- run
    def run(self, t_end: float) -> None:
        """Schedule the whole plan (or as much of it as fits before ``t_end``)."""
        self.t_drop = 0.0
        self.idle(self.rng.uniform(1.0, 2.5))
        comps = self.plan.components
        # Per component: return the tool, wait for a placement, shift the stance, pause.
        draws = self.rng.uniform(size=(len(comps) + 1, 4))
        draws[:, 1] = draws[:, 1] < self.sub.p_wait

        def needs_tool(c: Component) -> bool:
            return any(p == "screw" for p, _ in c.ops)

        def preamble(k: int) -> bool:
            """Whether component ``k`` starts with a tool exchange or a wait."""
            c = comps[k]
            return (
                (needs_tool(c) and not self.has_tool)
                or (not needs_tool(c) and self.has_tool and draws[k, 0] < 0.5)
                or bool(draws[k, 1])
            )

        for k, comp in enumerate(comps):
            if self.th > t_end:
                break
            if needs_tool(comp) and not self.has_tool:
                self._flush()
                self.r2h_tool()
            elif not needs_tool(comp) and self.has_tool and draws[k, 0] < 0.5:
                self._flush()
                hp = self.plan.names[f"tool_{self.tool_k % 12}"]
                self.tool_k += 1
                self.h2r(hp, "rack")
                self.has_tool = False
            if draws[k, 1]:
                self._flush()
                self.wait_robot(self.t_drop, "placement")
            self.work(comp)
            shift, pause = draws[k, 2] < 0.2, draws[k, 3] < 0.15
            if comp.removal == "h2r":
                self.h2r(comp.handover, "bin")
            elif comp.removal.startswith("pick"):
                # The person goes on with the next part while the robot picks this one.
                parallel = (
                    comp.removal == "pick_avoid"
                    and k + 1 < len(comps)
                    and not (shift or pause or preamble(k + 1))
                    and self.rng.uniform() < 0.85
                )
                self.pick(comp, comp.removal == "pick_assist", parallel)
            else:
                self.aside(comp)
            self.human.meta.setdefault("done", []).append(comp.name)
            if shift:
                self.shift_stance()
            if pause:
                self.idle(self.rng.uniform(0.5, 2.0))
        self._flush()
        self.idle(1.0)

    def _flush(self) -> None:
        """Play out a pending robot pick before a step that is not work on a component."""
        if self.pending is not None:
            self.th = max(self.th, self._pause(None))

    def events(self, n_frames: int, fps: float) -> np.ndarray:
        """(T,) int64 labels painted in priority order over ``idle``."""
        ev = np.zeros(n_frames, dtype=np.int64)
        for t0, t1, name in sorted(self.labels, key=lambda x: _PRIORITY[x[2]]):
            i0, i1 = int(np.ceil(t0 * fps)), int(np.ceil(t1 * fps))
            ev[max(i0, 0) : max(min(i1, n_frames), 0)] = _PRIORITY[name]
        return ev
