"""Pass 1 of a trial: the disassembly plan of one desktop PC.

:func:`plan_disassembly` draws which components the PC has, their order (side panel first,
motherboard last, cooler before motherboard), the fastening operations (screws need the
screwdriver, connectors are unplugged, latches pressed) and how each part leaves the case (robot
pick with the person stepping back or holding the case, human-to-robot handover, or put aside).
All robot task positions are known after this pass, so their IK is solved in one batch. Pass 2
(:class:`~prediflow.data.sim.tasks.Scheduler`) lays the steps out in time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from prediflow.data.sim.robot_motion import Layout
from prediflow.data.sim.skeleton import Subject

#: Handover poses for returning and re-fetching the screwdriver (``Plan.names["tool_<k>"]``).
N_TOOL_POSES = 12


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
    for k in range(N_TOOL_POSES):
        plan.names[f"tool_{k}"] = plan.add(layout.sample_handover(rng))
    return plan
