"""HRCDataModule on the tiny simulated study: splits, determinism, augmentation, multimodal GT."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from prediflow.data import load_trials
from tests.conftest import compose_cfg, tiny_overrides


@pytest.fixture(scope="module")
def dm(tmp_path_factory, cache_dir):
    cfg = compose_cfg("train", tiny_overrides(tmp_path_factory.mktemp("dm"), cache_dir))
    module = instantiate(cfg.data)
    module.setup()
    return module


def test_load_trials_by_name_matches_the_datamodule(dm, cache_dir) -> None:
    trials = load_trials("hrc_sim_tiny", cache_dir=str(cache_dir / "data"))
    expected = {t.trial_id for s in ("train", "val", "test") for t in dm.trials[s]}
    assert {t.trial_id for t in trials} == expected and len(trials) == 10
    by_id = {t.trial_id: t for t in trials}
    for t in dm.trials["test"]:
        assert np.array_equal(by_id[t.trial_id].human, t.human)


def test_splits_are_by_trial_and_windows_fit(dm) -> None:
    ids = {s: {t.trial_id for t in dm.trials[s]} for s in ("train", "val", "test")}
    assert not (ids["train"] & ids["val"]) and not (ids["train"] & ids["test"])
    for split in ("val", "test"):
        ds = dm.eval_dataset(split)
        for ti, s in ds.windows:
            assert s + dm.spec.total <= ds.trials[int(ti)].n_frames
        item = ds[0]
        assert item["human"].shape == (150, dm.n_joints, 3)
        assert item["robot"].shape[0] == 150 and item["events"].shape == (150,)


def test_train_windows_deterministic_per_epoch(dm) -> None:
    a, b, c = dm.train_dataset(0), dm.train_dataset(0), dm.train_dataset(1)
    assert np.array_equal(a.windows, b.windows)
    assert not np.array_equal(a.windows, c.windows)
    assert len(a) == dm.samples_per_epoch


def test_augmentation_keeps_the_interaction(dm) -> None:
    class FakeTrainer:
        training = True

    batch = next(iter(dm.train_dataloader()))
    dm.trainer = FakeTrainer()
    try:
        aug = dm.on_after_batch_transfer(dict(batch), 0)
    finally:
        dm.trainer = None
    # Rotation about z through the robot base and mirroring are isometries applied to both.
    d0 = torch.cdist(batch["human"].flatten(1, 2), batch["robot"].flatten(1, 2))
    d1 = torch.cdist(aug["human"].flatten(1, 2), aug["robot"].flatten(1, 2))
    assert torch.allclose(d0, d1, atol=1e-4)
    assert not torch.allclose(batch["human"], aug["human"])
    # Evaluation batches are never augmented.
    assert dm.on_after_batch_transfer(batch, 0) is batch


def test_multimodal_index_is_cached_and_contains_self(dm, cache_dir) -> None:
    index = dm.multimodal("test")
    assert all(i in ix for i, ix in enumerate(index))
    files = list((cache_dir / "data").glob("hrc_sim_tiny-mm-*.npz"))
    assert files
    dm._mm.clear()
    again = dm.multimodal("test")
    assert all(np.array_equal(a, b) for a, b in zip(index, again, strict=True))


def test_describe_reports_splits_and_probe(dm) -> None:
    from prediflow.data.describe import describe

    stats = describe(dm, with_checks=True)
    assert stats["splits"]["train"]["trials"] == 8
    assert set(stats["splits"]) == {"train", "val", "test"}  # no empty ood row
    assert 0.0 <= stats["splits"]["test"]["multimodal"]["share_unique_future"] <= 1.0
    assert "probe" in stats and "validation" in stats
