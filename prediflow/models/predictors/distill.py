"""SwiftDiff's two-stage distillation and a direct data loss, as pure loss functions.

SwiftDiff distils TransFusion (100-step DDIM) into a one-step TransFusion of the same
architecture, then into the MLP student (docs/design.md §8). **The distillation target and loss
are not public** (only inference code was released, docs/design.md §8); what follows is inferred
from the inference code and the paper's description:

* stage 1, ``one_step_teacher_loss``: the same start noise ``x_T`` goes through the multi-step
  teacher's DDIM sampler (with mask completion, no gradients) and through the one-step formula
  of the one-step teacher; the MSE between the two in DCT space is minimised;
* stage 2, ``student_loss``: the same ``x_T`` goes through the frozen one-step teacher and the
  student; the student's one-step x0 is regressed onto the teacher's, again MSE in DCT space.

One-step estimates are compared *before* mask completion (``complete=False``): completion is a
fixed linear map of the sample plus fresh noise, so comparing raw estimates removes that noise
from the loss; the student then also learns to reproduce the history. Because the estimate is
``(x_T - sqrt(1 - ah*) eps) / sqrt(ah*)`` for an ε-network, the loss on x0 is the eps loss
scaled by ``1 / ah* ~ 1270`` at t* = 981; choose the learning rate accordingly (a v-network's
one-step teacher, ``x0 = sqrt(ah*) x_T - sqrt(1 - ah*) v``, has no such factor).

Models are duck-typed: a one-step model has ``sample_one_step(cond, n, generator, x_T, complete)``
(:class:`TransFusion`, :class:`SwiftDiff`), a multi-step teacher has
``sample_ddim(cond, n, generator, x_T)`` (:class:`TransFusion`). A :class:`FrozenPredictor`
teacher is unwrapped. Teachers should be in eval mode (dropout); :class:`Distiller` ensures it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from prediflow.models.predictors.base import FrozenPredictor, unwrap


def _start_noise(cond: Tensor, generator: torch.Generator | None) -> Tensor:
    B, L, D = cond.shape
    return torch.randn(
        (B, 1, L, D), generator=generator, device=cond.device, dtype=cond.dtype
    )  # (B, 1, L, D)


def teacher_target(
    teacher: nn.Module,
    stage: str,
    cond: Tensor,
    x_T: Tensor,
    generator: torch.Generator | None = None,
) -> Tensor:
    """What the student of ``stage`` regresses onto, from the start noise ``x_T`` (no gradients).

    Args:
        teacher: the multi-step teacher (``stage="one_step_teacher"``, its DDIM sample) or the
            one-step teacher (``stage="student"``, its one-step x0 before completion).
        stage: ``"one_step_teacher"`` or ``"student"``.
        cond: (B, L, D) DCT of the padded observation.
        x_T: (B, 1, L, D) start noise.
        generator: RNG of the multi-step teacher's completion noise.

    Returns:
        (B, 1, L, D) target.
    """
    teacher = unwrap(teacher)
    with torch.no_grad():
        if stage == "one_step_teacher":
            return teacher.sample_ddim(cond, 1, generator, x_T)
        return teacher.sample_one_step(cond, 1, None, x_T, complete=False)


def student_estimate(student: nn.Module, cond: Tensor, x_T: Tensor) -> Tensor:
    """The student's one-step x0 from ``x_T`` before completion: (B, 1, L, D)."""
    return student.sample_one_step(cond, 1, None, x_T, complete=False)


def one_step_teacher_loss(
    student_teacher: nn.Module,
    multi_step_teacher: nn.Module,
    cond: Tensor,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Stage 1: one-step x0 of ``student_teacher`` vs the multi-step DDIM sample, same ``x_T``.

    Args:
        student_teacher: the one-step TransFusion being trained.
        multi_step_teacher: the trained multi-step TransFusion (frozen; no gradients).
        cond: (B, L, D) DCT of the padded observation.
        generator: optional RNG for the start noise and the teacher's completion noise.

    Returns:
        Scalar MSE in DCT space.
    """
    x_T = _start_noise(cond, generator)
    target = teacher_target(multi_step_teacher, "one_step_teacher", cond, x_T, generator)
    return F.mse_loss(student_estimate(student_teacher, cond, x_T), target)


def student_loss(
    student: nn.Module,
    one_step_teacher: nn.Module,
    cond: Tensor,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Stage 2: the student's one-step x0 vs the one-step teacher's, from the same ``x_T``.

    Args:
        student: the SwiftDiff MLP being trained.
        one_step_teacher: the trained one-step TransFusion (frozen; no gradients).
        cond: (B, L, D) DCT of the padded observation.
        generator: optional RNG for the start noise.

    Returns:
        Scalar MSE in DCT space.
    """
    x_T = _start_noise(cond, generator)
    target = teacher_target(one_step_teacher, "student", cond, x_T)
    return F.mse_loss(student_estimate(student, cond, x_T), target)


def direct_loss(
    model: nn.Module,
    x0: Tensor,
    cond: Tensor,
    mode: str = "x0",
    generator: torch.Generator | None = None,
) -> Tensor:
    """Train a one-step model on data, without a teacher.

    * ``"x0"``: regress the one-step estimate from pure noise ``x_T`` onto the data,
      ``|| one_step(x_T, cond) - x0 ||^2``;
    * ``"eps"``: the denoising loss at the single timestep t*,
      ``|| net(x_t*, cond) - target ||^2`` with ``x_t* = q_sample(x0, t*, eps)`` and the
      target the noise (or the velocity or clean data of a ``prediction="v"`` or ``"x0"`` model).

    Both converge to (a function of) the conditional mean ``E[x0 | cond]``: one-step regression
    cannot represent the multimodal distribution the distilled teacher maps ``x_T`` to, so
    samples vary little with ``x_T``. Use it as a deterministic baseline or a warm start.

    Args:
        model: one-step model with ``net``, ``diffusion``, ``t_star`` and ``sample_one_step``.
        x0: (B, L, D) clean DCT coefficients of the full window.
        cond: (B, L, D) DCT of the padded observation.
        mode: ``"x0"`` or ``"eps"``.
        generator: optional RNG.

    Returns:
        Scalar MSE.
    """
    if mode == "x0":
        pred = model.sample_one_step(cond, 1, generator, complete=False)[:, 0]  # (B, L, D)
        return F.mse_loss(pred, x0)
    if mode == "eps":
        noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        x_t = model.diffusion.q_sample(x0, model.t_star, noise)
        t = torch.full((x0.shape[0],), model.t_star, device=x0.device, dtype=torch.long)
        return F.mse_loss(model.net(x_t, t, cond, None), model.diffusion.target(x0, t, noise))
    raise ValueError(f"mode must be 'x0' or 'eps', got {mode!r}")


class TargetBank(nn.Module):
    """Fixed ``(condition, start noise, teacher target)`` triples, computed once.

    Distilling with a bank runs the teacher once per triple instead of once per student step.
    That matters because the multi-step teacher's DDIM sampler costs ``ddim_steps`` forward
    passes. Precomputing a dataset of noise-to-sample pairs is the distillation recipe of
    Luhman & Luhman, "Knowledge Distillation in Iterative Generative Models for Improved
    Sampling Speed" (2021). The buffers are not persistent: a resumed run rebuilds the same bank
    from its seed.

    Args:
        cond: (W, L, D) conditions.
        x_T: (W, 1, L, D) start noise.
        target: (W, 1, L, D) the teacher's outputs from ``x_T``.
    """

    def __init__(self, cond: Tensor, x_T: Tensor, target: Tensor) -> None:
        super().__init__()
        if not (len(cond) == len(x_T) == len(target)) or len(cond) == 0:
            raise ValueError(
                f"a target bank needs as many conditions, noises and targets (> 0), got "
                f"{len(cond)}, {len(x_T)}, {len(target)}"
            )
        self.register_buffer("cond", cond, persistent=False)
        self.register_buffer("x_T", x_T, persistent=False)
        self.register_buffer("target", target, persistent=False)

    def __len__(self) -> int:
        return int(self.cond.shape[0])

    def draw(
        self, n: int, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """``n`` triples drawn uniformly with replacement: (n, L, D), (n, 1, L, D) x 2."""
        idx = torch.randint(len(self), (n,), generator=generator, device=self.cond.device)
        return self.cond[idx], self.x_T[idx], self.target[idx]


def build_target_bank(
    student: nn.Module,
    teacher: nn.Module,
    stage: str,
    windows: Iterable[Tensor],
    size: int,
    generator: torch.Generator | None = None,
    on_batch: Callable[[int, int], None] | None = None,
) -> TargetBank:
    """Run the teacher on ``size`` training windows once and keep what the student regresses on.

    Args:
        student: the model being distilled (it defines the condition, ``split_window``).
        teacher: the teacher of ``stage`` (see :func:`teacher_target`).
        stage: ``"one_step_teacher"`` or ``"student"``.
        windows: batches of flat full windows (B, T, D), augmented as training sees them.
        size: W, triples to keep (>= 1).
        generator: RNG of the start noise and the teacher's completion noise.
        on_batch: called with ``(windows done, size)`` after each batch (progress lines).

    Raises:
        ValueError: ``size < 1``, or ``windows`` ran out before ``size`` windows.
    """
    if size < 1:
        raise ValueError(f"target bank size must be >= 1, got {size}")
    conds, noises, targets, total = [], [], [], 0
    for x_full in windows:
        with torch.no_grad():
            _, cond = student.split_window(x_full)  # (B, L, D)
        x_T = _start_noise(cond, generator)
        conds.append(cond)
        noises.append(x_T)
        targets.append(teacher_target(teacher, stage, cond, x_T, generator))
        total += len(cond)
        if on_batch is not None:
            on_batch(min(total, size), size)
        if total >= size:
            break
    if total < size:
        raise ValueError(f"target bank: the windows ran out after {total} of {size}")
    cat = lambda xs: torch.cat(xs)[:size]  # noqa: E731
    return TargetBank(cat(conds), cat(noises), cat(targets))


class Distiller(nn.Module):
    """Training wrapper with the predictors' ``loss(x_full)`` interface for one distillation stage.

    ``stage="one_step_teacher"`` uses :func:`one_step_teacher_loss`, ``stage="student"``
    :func:`student_loss`. The teacher is wrapped in a :class:`FrozenPredictor` (eval mode, no
    gradients). Save ``distiller.student`` after training; the wrapper's own state dict also
    holds the teacher.

    Args:
        student: the model being trained (a one-step TransFusion or a SwiftDiff).
        teacher: the trained teacher (multi-step TransFusion for stage 1, one-step for stage 2).
        stage: ``"one_step_teacher"`` or ``"student"``.
    """

    def __init__(self, student: nn.Module, teacher: nn.Module, stage: str = "student") -> None:
        super().__init__()
        if stage not in {"one_step_teacher", "student"}:
            raise ValueError(f"stage must be 'one_step_teacher' or 'student', got {stage!r}")
        self.student = student
        self.teacher = (
            teacher if isinstance(teacher, FrozenPredictor) else FrozenPredictor(teacher)
        )
        self.stage = stage
        self.bank: TargetBank | None = None

    def use_bank(self, bank: TargetBank | None) -> None:
        """Train on a :class:`TargetBank` (``None``: the teacher runs at every step again)."""
        self.bank = bank

    def loss(self, x_full: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Distillation loss on the condition of the windows ``x_full`` (B, T, D).

        With a bank (in training mode) the batch only sets how many triples are drawn from it:
        the conditions, noises and targets are the bank's. In eval mode (validation) the teacher
        runs on the given windows, so the val loss measures held-out windows, not the bank.
        """
        if self.bank is not None and self.training:
            cond, x_T, target = self.bank.draw(x_full.shape[0], generator)
            return F.mse_loss(student_estimate(self.student, cond, x_T), target)
        _, cond = self.student.split_window(x_full)
        fn = one_step_teacher_loss if self.stage == "one_step_teacher" else student_loss
        return fn(self.student, self.teacher, cond, generator)

    def sample(self, cond: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """The student's ``sample``; (B, L, D) -> (B, N, L, D)."""
        return self.student.sample(cond, n, generator)
