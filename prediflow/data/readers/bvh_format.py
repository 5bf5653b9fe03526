"""The BVH (Biovision hierarchy) file format: parse the text, then forward kinematics.

:func:`parse_bvh` turns the text into a :class:`Bvh` (native units and axes);
:func:`bvh_positions` gives the world positions of its joints per frame.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

_CHANNELS = {f"{a}{k}" for a in "xyz" for k in ("position", "rotation")}


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file (native units and axes).

    Attributes:
        names: joint names in file order; End Sites are named ``<parent>_end``.
        parents: parent index per joint (-1 for the root); parents precede children.
        offsets: (J, 3) OFFSET of each joint in its parent's frame.
        channels: channel names per joint, in file order (End Sites have none).
        end_site: whether each joint is an End Site.
        motion: (F, C) channel values per frame, C = total number of channels.
        frame_time: seconds per frame.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_site: tuple[bool, ...]
    motion: np.ndarray
    frame_time: float

    @property
    def fps(self) -> float:
        """Frame rate; ``1 / frame_time`` snapped to an integer within 0.1 % (.0083333 -> 120)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps


def _float(tok: str, line: int, source: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise ValueError(f"{source}:{line}: malformed number {tok!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{source}:{line}: non-finite number {tok!r}")
    return v


def parse_bvh(text: str, source: str = "<bvh>") -> Bvh:
    """Parse the text of a BVH file (HIERARCHY + MOTION).

    Args:
        text: the file's content.
        source: name used in error messages (usually the path).

    Returns:
        The parsed :class:`Bvh`.

    Raises:
        ValueError: on a syntax error, a malformed number, or a frame / channel count mismatch,
            naming ``source`` and the line.
    """
    lines = text.splitlines()
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)
    if motion_at is None:
        raise ValueError(f"{source}: no MOTION section")
    # (token, line number) pairs of the hierarchy section
    toks = [(t, i + 1) for i, ln in enumerate(lines[:motion_at]) for t in ln.split()]
    if not toks or toks[0][0] != "HIERARCHY":
        raise ValueError(f"{source}: file must start with HIERARCHY")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_site: list[bool] = []
    stack: list[int] = []  # open joints
    pending: int | None = None  # joint declared, waiting for its "{"
    i = 1

    def need(n: int, what: str, line: int) -> None:
        if i + n >= len(toks):
            raise ValueError(f"{source}:{line}: truncated {what}")

    while i < len(toks):
        tok, line = toks[i]
        if tok in ("ROOT", "JOINT") or tok == "End":
            need(1, tok, line)
            if tok == "ROOT" and (stack or names):
                raise ValueError(f"{source}:{line}: only one ROOT is supported")
            if tok != "ROOT" and not stack:
                raise ValueError(f"{source}:{line}: {tok} outside ROOT")
            if tok == "End":
                if toks[i + 1][0] != "Site":
                    raise ValueError(f"{source}:{line}: expected 'End Site'")
                name = f"{names[stack[-1]]}_end"
            else:
                name = toks[i + 1][0]
                if name in names:
                    raise ValueError(f"{source}:{line}: duplicate joint name {name!r}")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            end_site.append(tok == "End")
            pending = len(names) - 1
            i += 2
        elif tok == "{":
            if pending is None:
                raise ValueError(f"{source}:{line}: '{{' without a joint")
            stack.append(pending)
            pending = None
            i += 1
        elif tok == "}":
            if not stack:
                raise ValueError(f"{source}:{line}: unbalanced '}}'")
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            need(3, "OFFSET", line)
            if not stack:
                raise ValueError(f"{source}:{line}: OFFSET outside a joint")
            offsets[stack[-1]] = [_float(t, ln, source) for t, ln in toks[i + 1 : i + 4]]
            i += 4
        elif tok == "CHANNELS":
            need(1, "CHANNELS", line)
            if not stack or end_site[stack[-1]]:
                raise ValueError(f"{source}:{line}: CHANNELS outside a joint")
            try:
                n = int(toks[i + 1][0])
            except ValueError:
                raise ValueError(f"{source}:{line}: malformed channel count") from None
            need(1 + n, "CHANNELS", line)
            chans = tuple(t for t, _ in toks[i + 2 : i + 2 + n])
            unknown = [c for c in chans if c.lower() not in _CHANNELS]
            if unknown:
                raise ValueError(f"{source}:{line}: unknown channels {unknown}")
            channels[stack[-1]] = chans
            i += 2 + n
        else:
            raise ValueError(f"{source}:{line}: unexpected token {tok!r} in HIERARCHY")
    if stack or pending is not None:
        raise ValueError(f"{source}: HIERARCHY has unclosed '{{'")
    if not names:
        raise ValueError(f"{source}: HIERARCHY declares no joints")

    # MOTION: "Frames: N", "Frame Time: dt", then N lines of C numbers.
    body = [(ln.strip(), k + 1) for k, ln in enumerate(lines) if k > motion_at and ln.strip()]
    if len(body) < 2:
        raise ValueError(f"{source}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    (frames_ln, l1), (ft_ln, l2) = body[0], body[1]
    m1 = re.fullmatch(r"Frames:\s*(\S+)", frames_ln)
    m2 = re.fullmatch(r"Frame Time:\s*(\S+)", ft_ln)
    if m1 is None or m2 is None:
        raise ValueError(f"{source}:{l1}: expected 'Frames: N' then 'Frame Time: dt'")
    try:
        n_frames = int(m1.group(1))
    except ValueError:
        raise ValueError(f"{source}:{l1}: malformed frame count {m1.group(1)!r}") from None
    frame_time = _float(m2.group(1), l2, source)
    if frame_time <= 0:
        raise ValueError(f"{source}:{l2}: Frame Time must be > 0, got {frame_time}")
    rows = body[2:]
    if len(rows) != n_frames:
        raise ValueError(f"{source}: declares {n_frames} frames but has {len(rows)} frame lines")
    n_ch = sum(len(c) for c in channels)
    motion = np.empty((n_frames, n_ch), dtype=np.float64)
    for f, (row, ln) in enumerate(rows):
        parts = row.split()
        if len(parts) != n_ch:
            raise ValueError(f"{source}:{ln}: {len(parts)} values, expected {n_ch} channels")
        try:
            motion[f] = np.array(parts, dtype=np.float64)
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise ValueError(f"{source}:{ln}: malformed number {bad!r}") from None
    if not np.isfinite(motion).all():
        f = int(np.argwhere(~np.isfinite(motion))[0, 0])
        raise ValueError(f"{source}:{rows[f][1]}: non-finite value in frame {f}")
    return Bvh(
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.asarray(offsets, dtype=np.float64),
        channels=tuple(channels),
        end_site=tuple(end_site),
        motion=motion,
        frame_time=frame_time,
    )


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _axis_rotation(axis: str, deg: np.ndarray) -> np.ndarray:
    """(F,) angles in degrees -> (F, 3, 3) right-handed rotations about ``axis``."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "x":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == "y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)  # (F, 3, 3)


def bvh_positions(bvh: Bvh) -> np.ndarray:
    """World positions of all joints by forward kinematics (native units and axes).

    A joint's local rotation is the product of its per-axis rotations in channel order
    (intrinsic; ``Zrotation Yrotation Xrotation`` gives ``Rz @ Ry @ Rx``), angles in degrees.
    Its local translation is ``OFFSET`` plus any position channels. Then
    ``p_j = p_parent + R_parent @ t_j`` and ``R_j = R_parent @ R_local``.

    Args:
        bvh: a parsed file.

    Returns:
        (F, J, 3) positions, J counting End Sites.
    """
    F, J = bvh.motion.shape[0], len(bvh.names)
    pos = np.zeros((F, J, 3))
    rot = np.zeros((F, J, 3, 3))
    col = 0
    for j in range(J):
        R = np.broadcast_to(np.eye(3), (F, 3, 3))
        t = np.broadcast_to(bvh.offsets[j], (F, 3)).copy()
        for name in bvh.channels[j]:
            axis, kind = name[0].lower(), name[1:].lower()
            v = bvh.motion[:, col]
            col += 1
            if kind == "rotation":
                R = R @ _axis_rotation(axis, v)
            else:
                t[:, "xyz".index(axis)] += v
        p = bvh.parents[j]
        if p < 0:
            pos[:, j], rot[:, j] = t, R
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", rot[:, p], t)
            rot[:, j] = rot[:, p] @ R
    return pos
