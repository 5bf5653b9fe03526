"""Rigid augmentations that keep a human-robot interaction consistent (pure torch).

Positions are in the robot-base frame, z up, so the transforms that leave the physics of the
scene unchanged are a rotation about the vertical axis through the base (the origin) and
reflections of the horizontal axes::

    rotate_z:  (x, y, z) -> (x cos a - y sin a,  x sin a + y cos a,  z)
    mirror_x:  (x, y, z) -> (-x, y, z)
    mirror_y:  (x, y, z) -> (x, -y, z)

Human and robot of one sample always get the same transform, so every human-robot distance is
preserved. :func:`augment` follows TransFusion's recipe (rotation with p=0.5, x-mirror with p=0.5,
y-mirror with p=0.5, see docs/design.md §7) but draws the transform **per sample** by default
(TransFusion draws one per batch): a batch then covers more orientations, and the expected
transform distribution is the same. Pass ``per_sample=False`` for the anchor's behaviour.

A mirror changes the chirality of the body: the joint named "left" moves to the right side.
By default the names are kept (as in TransFusion); pass ``human_flip`` (a left/right joint
permutation) to relabel mirrored humans so that "left" stays on the left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor


def _check_points(x: Tensor, name: str) -> None:
    if x.dim() < 2 or x.shape[-1] != 3:
        raise ValueError(f"{name} must be (B, ..., 3), got {tuple(x.shape)}")


def _per_batch(v: Tensor, x: Tensor, name: str) -> Tensor:
    """Reshape a (B,) vector to (B, 1, ..., 1) so that it broadcasts over ``x`` (B, ..., 3)."""
    if v.dim() != 1 or v.shape[0] != x.shape[0]:
        raise ValueError(f"{name} must be (B,) with B={x.shape[0]}, got {tuple(v.shape)}")
    return v.to(device=x.device, dtype=x.dtype).reshape((-1,) + (1,) * (x.dim() - 1))


def rotate_z(x: Tensor, angle: Tensor) -> Tensor:
    """Rotate points about the vertical (z) axis through the origin.

    Args:
        x: (B, ..., 3) points.
        angle: (B,) angles in radians (counter-clockwise seen from above).

    Returns:
        (B, ..., 3) rotated points, same dtype and device as ``x``.
    """
    _check_points(x, "x")
    a = _per_batch(angle, x, "angle")[..., 0]  # (B, 1, ..., 1) without the coordinate axis
    c, s = torch.cos(a), torch.sin(a)
    px, py, pz = x.unbind(-1)
    return torch.stack((c * px - s * py, s * px + c * py, pz), dim=-1)


def mirror(x: Tensor, axis: int, flip: Tensor | None = None) -> Tensor:
    """Reflect points across the plane ``coordinate[axis] = 0`` (negate one coordinate).

    Args:
        x: (B, ..., 3) points.
        axis: 0 (mirror x) or 1 (mirror y); z is never mirrored (gravity).
        flip: optional (B,) bool, which samples to mirror (default: all).

    Returns:
        (B, ..., 3) points, same dtype and device as ``x``.
    """
    _check_points(x, "x")
    if axis not in (0, 1):
        raise ValueError(f"mirror axis must be 0 (x) or 1 (y), got {axis}")
    sign = torch.ones(3, dtype=x.dtype, device=x.device)
    sign[axis] = -1.0
    if flip is None:
        return x * sign
    f = _per_batch(flip, x, "flip").bool()  # (B, 1, ..., 1)
    return torch.where(f, x * sign, x)


def mirror_x(x: Tensor, flip: Tensor | None = None) -> Tensor:
    """Negate the x coordinate of the samples selected by ``flip`` (see :func:`mirror`)."""
    return mirror(x, 0, flip)


def mirror_y(x: Tensor, flip: Tensor | None = None) -> Tensor:
    """Negate the y coordinate of the samples selected by ``flip`` (see :func:`mirror`)."""
    return mirror(x, 1, flip)


def _bernoulli(
    p: float, n: int, generator: torch.Generator | None, device: torch.device
) -> Tensor:
    # Draw on the generator's device (CPU generators cannot sample CUDA tensors), then move.
    gen_device = generator.device if generator is not None else torch.device("cpu")
    u = torch.rand(n, generator=generator, device=gen_device, dtype=torch.float64)
    return (u < p).to(device)


def augment(
    human: Tensor,
    robot: Tensor | None = None,
    generator: torch.Generator | None = None,
    p_rotate: float = 0.5,
    p_mirror_x: float = 0.5,
    p_mirror_y: float = 0.5,
    per_sample: bool = True,
    human_flip: Sequence[int] | None = None,
) -> tuple[Tensor, Tensor | None]:
    """Randomly rotate about z and mirror x / y, identically for a sample's human and robot.

    The order is rotate, then mirror x, then mirror y; the rotation angle is uniform in
    ``[0, 2 pi)``. Inputs are never modified.

    Args:
        human: (B, T, J, 3) human joint positions.
        robot: optional (B, T, K, 3) robot (or partner) keypoints in the same frame.
        generator: source of randomness (default: torch's global generator).
        p_rotate: probability of a random rotation.
        p_mirror_x: probability of mirroring x.
        p_mirror_y: probability of mirroring y.
        per_sample: draw one transform per sample (default) or one for the whole batch
            (TransFusion's behaviour).
        human_flip: optional permutation of the J joints (left <-> right) applied to the
            humans whose transform contains an odd number of mirrors, so joint names keep
            their side. Default: no relabelling.

    Returns:
        ``(human, robot)`` transformed, same shapes, dtypes and devices (``robot`` None if
        given None).

    Raises:
        ValueError: on bad shapes, batch mismatch, probabilities outside [0, 1] or a bad
            ``human_flip``.
    """
    if human.dim() != 4 or human.shape[-1] != 3:
        raise ValueError(f"human must be (B, T, J, 3), got {tuple(human.shape)}")
    B, T, J, _ = human.shape
    if robot is not None and (
        robot.dim() != 4 or robot.shape[:2] != (B, T) or robot.shape[-1] != 3
    ):
        raise ValueError(f"robot must be (B={B}, T={T}, K, 3), got {tuple(robot.shape)}")
    for name, p in (
        ("p_rotate", p_rotate),
        ("p_mirror_x", p_mirror_x),
        ("p_mirror_y", p_mirror_y),
    ):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {p}")
    perm = None
    if human_flip is not None:
        perm = torch.as_tensor(list(human_flip), dtype=torch.long, device=human.device)
        if perm.shape != (J,) or not torch.equal(
            perm.sort().values, torch.arange(J, device=human.device)
        ):
            raise ValueError(
                f"human_flip must be a permutation of range({J}), got {list(human_flip)}"
            )

    n = B if per_sample else 1
    dev = human.device
    gen_device = generator.device if generator is not None else torch.device("cpu")
    # Always draw all four variables, so the random stream does not depend on the outcomes.
    do_rot = _bernoulli(p_rotate, n, generator, dev)
    angle = torch.rand(n, generator=generator, device=gen_device, dtype=torch.float64)
    angle = angle.to(dev) * (2.0 * math.pi)
    do_mx = _bernoulli(p_mirror_x, n, generator, dev)
    do_my = _bernoulli(p_mirror_y, n, generator, dev)
    angle = torch.where(do_rot, angle, torch.zeros_like(angle))
    if not per_sample:
        angle, do_mx, do_my = angle.expand(B), do_mx.expand(B), do_my.expand(B)

    def apply(x: Tensor) -> Tensor:
        # The angle is cast to x's dtype inside rotate_z; cos/sin of 0 are exact, so
        # unrotated samples come back unchanged.
        y = rotate_z(x, angle)
        y = mirror(y, 0, do_mx)
        return mirror(y, 1, do_my)

    human_out = apply(human)
    if perm is not None:
        odd = (do_mx ^ do_my).reshape(B, 1, 1, 1)  # an odd number of reflections flips chirality
        human_out = torch.where(odd, human_out[:, :, perm], human_out)
    robot_out = None if robot is None else apply(robot)
    return human_out, robot_out
