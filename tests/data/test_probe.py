"""The interaction probe on data other than the simulator's (the handover recordings' layout)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from prediflow.data.probe import interaction_probe, window_label
from tests.helpers import toy_trials

PHASES = ("approach", "transfer", "retreat")


def lagged_trials(splits: tuple[str, ...], lag: int = 45, seed: int = 0) -> list:
    """Toy trials whose person follows the partner's path ``lag`` frames later, with phases.

    The partner wanders (random low-frequency sinusoids per trial); the person's every joint is
    the partner's first keypoint ``lag`` frames earlier plus a rest offset, so the partner's
    observed past tells part of the person's future.
    """
    rng = np.random.default_rng(seed)
    base = toy_trials(seconds=(12.0,) * len(splits), splits=splits, seed=seed)
    out = []
    for tr in base:
        T = tr.n_frames
        t = np.arange(T + lag) / tr.fps
        f = rng.uniform(0.2, 0.5, (3, 3))  # (component, axis) frequencies in Hz
        phase = rng.uniform(0, 6, 3)
        path = sum(0.3 * np.sin(2 * np.pi * f[c] * t[:, None] + phase[c]) for c in range(3))
        robot = tr.robot + path[lag:, None, :]  # (T, K, 3)
        human = tr.human[:1] + path[:T, None, :]  # (T, J, 3): the partner, lag frames later
        events = np.repeat(np.arange(3), [T // 3, T // 3, T - 2 * (T // 3)])  # thirds
        out.append(
            dataclasses.replace(tr, human=human, robot=robot, events=events, event_names=PHASES)
        )
    return out


def test_window_labels_follow_the_majority_when_no_interaction_label_is_there() -> None:
    tr = lagged_trials(("train",))[0]
    third = tr.n_frames // 3
    assert window_label(tr, third - 10, third + 50) == "transfer"  # 10 approach, 50 transfer
    assert window_label(tr, third - 50, third + 10) == "approach"
    assert window_label(dataclasses.replace(tr, events=None, event_names=None), 0, 9) == "idle"


def test_the_probe_measures_a_partner_that_leads_and_breaks_it_down_by_phase() -> None:
    splits = ("train",) * 8 + ("val", "test", "ood", "ood")
    probe = interaction_probe(lagged_trials(splits))
    assert list(probe) == ["val", "test", "heldout", "ood"]
    held = probe["heldout"]
    assert held["n"] == probe["val"]["n"] + probe["test"]["n"], "ood is not pooled"
    assert held["ade_robot"] < held["ade_human"] and held["gain"] > 0.2
    assert list(held["per_event"]) == list(PHASES)  # vocabulary order, every phase present
    assert sum(v["n"] for v in held["per_event"].values()) == held["n"]
    assert probe["ood"]["gain"] > 0.2


def test_several_penalties_are_chosen_on_val_per_regression() -> None:
    splits = ("train",) * 8 + ("val", "test")
    trials = lagged_trials(splits)
    grid = interaction_probe(trials, ridge=(1e3, 1e-2, 1e4))
    fixed = interaction_probe(trials, ridge=1e-2)
    assert grid["test"]["ridge_human"] == grid["test"]["ridge_robot"] == 1e-2  # far the best
    assert grid["test"]["ade_robot"] == fixed["test"]["ade_robot"]
    with pytest.raises(ValueError, match="needs val trials"):
        interaction_probe([t for t in trials if t.split != "val"], ridge=(0.1, 1.0))


def test_a_partner_that_tells_nothing_gains_nothing() -> None:
    """The same person with the partner streams shuffled across trials: no gain to find."""
    splits = ("train",) * 8 + ("val", "test")
    trials = lagged_trials(splits)
    robots = [tr.robot for tr in lagged_trials(splits, seed=1)]  # another draw of the paths
    shuffled = [dataclasses.replace(tr, robot=r) for tr, r in zip(trials, robots, strict=True)]
    held = interaction_probe(shuffled)["heldout"]
    assert held["gain"] < 0.02


def test_max_windows_keeps_the_evaluations_windows() -> None:
    """With max_windows the probe scores the windows the evaluation keeps (evenly spaced)."""
    from prediflow.data.windows import evenly_kept

    splits = ("train",) * 8 + ("val", "test")
    trials = lagged_trials(splits)
    full = interaction_probe(trials)
    few = interaction_probe(trials, max_windows=5)
    assert few["test"]["n"] == 5 < full["test"]["n"]
    kept = evenly_kept(np.arange(full["test"]["n"]), 5)
    assert kept[0] == 0 and kept[-1] == full["test"]["n"] - 1 and len(kept) == 5
    assert evenly_kept(np.arange(3), None).tolist() == [0, 1, 2]


def test_the_human_only_regression_from_the_leading_block_equals_one_fit_on_its_own() -> None:
    """The probe fits the human-only ridge from the robot-informed sums' leading block."""
    from prediflow.data.probe import _Ridge

    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 7)) * rng.uniform(0.1, 3.0, 7) + rng.normal(size=7)
    y = x[:, :4] @ rng.normal(size=(4, 5)) + 0.1 * rng.normal(size=(300, 5))
    full, alone = _Ridge(7, 5), _Ridge(4, 5)
    for part in np.array_split(np.arange(300), 3):  # chunked, as the probe accumulates
        full.add(x[part], y[part])
        alone.add(x[part, :4], y[part])
    sub = full.leading(4)
    sub.solve(0.1)
    alone.solve(0.1)
    assert np.allclose(sub.w, alone.w, atol=1e-12) and np.allclose(sub.ym, alone.ym)
    assert np.allclose(sub.predict(x[:, :4]), alone.predict(x[:, :4]), atol=1e-12)
    full.solve(0.1)  # the full statistics are left intact by taking the block
    assert full.w.shape == (7, 5)


def test_one_eigendecomposition_serves_every_penalty_as_the_normal_equations_do() -> None:
    """Each penalty's weights solve (G + r n I) w = b, and scoring in the eigenbasis agrees."""
    from prediflow.data.probe import _Ridge

    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 6)) * rng.uniform(0.1, 3.0, 6)
    y = x @ rng.normal(size=(6, 4)) + rng.normal(size=(200, 4))
    fit = _Ridge(6, 4)
    fit.add(x, y)
    held = rng.normal(size=(30, 6))
    for r in (1e-3, 1e-1, 10.0):
        fit.solve(r)
        xs = (x - x.mean(0)) / x.std(0)  # the standardised features, by hand
        w_std = np.linalg.solve(xs.T @ xs + r * 200 * np.eye(6), xs.T @ (y - y.mean(0)))
        assert np.allclose(fit.w, w_std / x.std(0)[:, None], atol=1e-9)
        assert np.allclose(fit.predict_basis(fit.basis(held), r), fit.predict(held), atol=1e-9)
