"""Tests for prediflow.ops.transforms (rotation / mirror augmentation)."""

from __future__ import annotations

import math

import pytest
import torch

from prediflow.ops.transforms import augment, mirror_x, mirror_y, rotate_z


def _scene(B: int = 16, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    human = torch.randn(B, 5, 4, 3, generator=g, dtype=dtype)
    robot = torch.randn(B, 5, 2, 3, generator=g, dtype=dtype)
    return human, robot


def test_rotate_z_quarter_turn() -> None:
    x = torch.tensor([[[1.0, 0.0, 2.0]], [[1.0, 0.0, 2.0]]])  # (B=2, 1, 3)
    y = rotate_z(x, torch.tensor([math.pi / 2, 0.0]))
    torch.testing.assert_close(y[0, 0], torch.tensor([0.0, 1.0, 2.0]), atol=1e-7, rtol=0)
    assert torch.equal(y[1], x[1])


def test_mirrors() -> None:
    x = torch.tensor([[[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]]])
    assert torch.equal(mirror_x(x)[0, 0], torch.tensor([-1.0, 2.0, 3.0]))
    assert torch.equal(mirror_y(x)[0, 0], torch.tensor([1.0, -2.0, 3.0]))
    y = mirror_x(x, torch.tensor([True, False]))
    assert torch.equal(y[1], x[1]) and y[0, 0, 0] == -1.0


@pytest.mark.parametrize("per_sample", [True, False])
def test_augment_preserves_interaction(per_sample: bool) -> None:
    human, robot = _scene()
    h0, r0 = human.clone(), robot.clone()
    g = torch.Generator().manual_seed(3)
    h, r = augment(
        human, robot, g, p_rotate=1.0, p_mirror_x=0.5, p_mirror_y=0.5, per_sample=per_sample
    )
    assert h.shape == human.shape and r.shape == robot.shape
    assert h.dtype == human.dtype and r.device == robot.device
    # human-robot and human-human distances unchanged, heights unchanged
    torch.testing.assert_close(
        torch.cdist(h.flatten(1, 2), r.flatten(1, 2)),
        torch.cdist(human.flatten(1, 2), robot.flatten(1, 2)),
    )
    torch.testing.assert_close(
        torch.cdist(h.flatten(1, 2), h.flatten(1, 2)),
        torch.cdist(human.flatten(1, 2), human.flatten(1, 2)),
    )
    assert torch.equal(h[..., 2], human[..., 2]) and torch.equal(r[..., 2], robot[..., 2])
    # distance to the vertical axis through the robot base is preserved too
    torch.testing.assert_close(h[..., :2].norm(dim=-1), human[..., :2].norm(dim=-1))
    assert torch.equal(human, h0) and torch.equal(robot, r0)  # inputs untouched
    assert not torch.allclose(h, human)  # something happened


def test_augment_per_batch_is_one_transform() -> None:
    human, robot = _scene(B=8)
    shared = human[:1].expand(8, -1, -1, -1).clone()
    h, _ = augment(shared, None, torch.Generator().manual_seed(5), p_rotate=1.0, per_sample=False)
    assert torch.allclose(h, h[:1].expand_as(h))
    h, _ = augment(shared, None, torch.Generator().manual_seed(5), p_rotate=1.0, per_sample=True)
    assert not torch.allclose(h, h[:1].expand_as(h))


def test_augment_deterministic_and_probabilities() -> None:
    human, robot = _scene(dtype=torch.float32)
    a = augment(human, robot, torch.Generator().manual_seed(7))
    b = augment(human, robot, torch.Generator().manual_seed(7))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert a[0].dtype == torch.float32
    h, r = augment(human, robot, torch.Generator().manual_seed(7), 0.0, 0.0, 0.0)
    assert torch.equal(h, human) and torch.equal(r, robot)
    h, r = augment(human, None, None, 0.0, 1.0, 0.0)
    assert r is None and torch.equal(h[..., 0], -human[..., 0])


def test_human_flip_relabels_odd_mirrors() -> None:
    human, _ = _scene(B=4)
    perm = [0, 2, 1, 3]
    h, _ = augment(human, None, None, 0.0, 1.0, 0.0, human_flip=perm)
    expected = human[:, :, perm] * torch.tensor([-1.0, 1.0, 1.0], dtype=human.dtype)
    assert torch.equal(h, expected)
    h, _ = augment(human, None, None, 0.0, 1.0, 1.0, human_flip=perm)  # two mirrors: no relabel
    assert torch.equal(h, human * torch.tensor([-1.0, -1.0, 1.0], dtype=human.dtype))


def test_augment_errors() -> None:
    human, robot = _scene()
    with pytest.raises(ValueError, match="human must be"):
        augment(human[0], robot)
    with pytest.raises(ValueError, match="robot must be"):
        augment(human, robot[:3])
    with pytest.raises(ValueError, match="p_rotate"):
        augment(human, robot, p_rotate=1.5)
    with pytest.raises(ValueError, match="permutation"):
        augment(human, robot, human_flip=[0, 0, 1, 2])
    with pytest.raises(ValueError, match="angle must be"):
        rotate_z(human, torch.zeros(3))
