"""The teacher-target bank: the teacher runs once per kept window, not once per student step."""

from __future__ import annotations

import pytest
import torch

from prediflow.models.predictors.distill import (
    Distiller,
    TargetBank,
    build_target_bank,
    teacher_target,
)
from prediflow.models.registry import build_net

SHAPES = {"t_obs": 4, "t_pred": 6, "n_joints": 2, "n_dct": 5}
TEACHER = {
    "_target_": "prediflow.models.predictors.transfusion.TransFusion",
    "latent": 16,
    "depth": 1,
    "ff_dim": 16,
    "ddim_steps": 5,
}
STUDENT = {"_target_": "prediflow.models.predictors.swiftdiff.SwiftDiff", "latent": 16, "depth": 1}


def models() -> tuple[torch.nn.Module, torch.nn.Module]:
    torch.manual_seed(0)
    teacher = build_net("predictor", TEACHER, **SHAPES).eval()
    student = build_net("predictor", STUDENT, **SHAPES)
    return student, teacher


def windows(batch: int, n_batches: int):  # noqa: ANN201
    g = torch.Generator().manual_seed(1)
    T = SHAPES["t_obs"] + SHAPES["t_pred"]
    for _ in range(n_batches):
        yield torch.randn(batch, T, 3 * SHAPES["n_joints"], generator=g) * 0.1


class CountingTeacher(torch.nn.Module):
    """Forwards to a teacher and counts its DDIM calls."""

    def __init__(self, teacher: torch.nn.Module) -> None:
        super().__init__()
        self.inner, self.calls = teacher, 0

    def sample_ddim(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        self.calls += 1
        return self.inner.sample_ddim(*args, **kwargs)


def test_bank_holds_the_teachers_outputs_for_its_noise() -> None:
    student, teacher = models()
    bank = build_target_bank(student, teacher, "student", windows(8, 3), size=20)
    assert len(bank) == 20 and bank.x_T.shape == (20, 1, 5, 6)
    again = teacher_target(teacher, "student", bank.cond, bank.x_T)  # deterministic given x_T
    assert torch.allclose(again, bank.target, atol=1e-6)
    cond, x_T, target = bank.draw(7, torch.Generator().manual_seed(0))
    hit = [int((bank.x_T == x_T[i]).all(dim=(1, 2, 3)).nonzero()[0]) for i in range(7)]
    assert torch.equal(bank.cond[hit], cond) and torch.equal(bank.target[hit], target)


def test_teacher_runs_once_per_bank_batch_not_per_student_step() -> None:
    student, teacher = models()
    counting = CountingTeacher(teacher)
    distiller = Distiller(student, counting, stage="one_step_teacher")
    bank = build_target_bank(student, counting, "one_step_teacher", windows(16, 10), size=48)
    assert counting.calls == 3  # ceil(48 / 16) batches of windows
    distiller.use_bank(bank)
    for x in windows(16, 5):
        distiller.loss(x).backward()
    assert counting.calls == 3
    distiller.eval()  # validation scores held-out windows through the teacher, not the bank
    distiller.loss(next(windows(16, 1)))
    assert counting.calls == 4
    distiller.train()
    distiller.use_bank(None)
    distiller.loss(next(windows(16, 1)))
    assert counting.calls == 5  # without the bank the teacher runs inside the step again


def test_student_loss_on_the_bank_falls() -> None:
    student, teacher = models()
    distiller = Distiller(student, teacher, stage="one_step_teacher")
    distiller.use_bank(build_target_bank(student, teacher, "one_step_teacher", windows(32, 2), 64))
    opt = torch.optim.Adam(student.parameters(), lr=3e-3)
    losses = []
    for x in windows(32, 60):
        loss = distiller.loss(x)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert sum(losses[-10:]) < 0.5 * sum(losses[:10])


def test_bank_errors_are_clear() -> None:
    student, teacher = models()
    with pytest.raises(ValueError, match="ran out after 16 of 100"):
        build_target_bank(student, teacher, "student", windows(8, 2), size=100)
    with pytest.raises(ValueError, match="size must be >= 1"):
        build_target_bank(student, teacher, "student", windows(8, 2), size=0)
    with pytest.raises(ValueError, match="as many conditions"):
        TargetBank(torch.zeros(2, 5, 6), torch.zeros(3, 1, 5, 6), torch.zeros(2, 1, 5, 6))


def test_pretrain_distils_with_a_bank(tmp_path, cache_dir, caplog) -> None:
    from prediflow.tasks.pretrain import run
    from tests.conftest import compose_cfg, tiny_overrides

    cfg = compose_cfg(
        "pretrain",
        [
            *tiny_overrides(tmp_path, cache_dir),
            "predictor=swiftdiff",
            "recipe.swiftdiff.two_stage=false",
            "predictor.train.target_bank=64",
        ],
    )
    with caplog.at_level("INFO", logger="prediflow.tasks.pretrain"):
        metrics, _ = run(cfg)
    assert any("teacher-target bank: 64 windows" in r.getMessage() for r in caplog.records)
    assert metrics["test"]["ade_best"] > 0


def test_bank_progress_counts_windows_up_to_its_size() -> None:
    student, teacher = models()
    seen: list[tuple[int, int]] = []
    build_target_bank(
        student,
        teacher,
        "student",
        windows(8, 5),
        size=20,
        on_batch=lambda d, t: seen.append((d, t)),
    )
    assert seen == [(8, 20), (16, 20), (20, 20)]  # the last batch is cut to the bank's size
