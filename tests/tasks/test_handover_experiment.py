"""experiment=handover_cpu end to end on synthetic handover pickles, at tiny sizes (issue #16).

One run trains on the normal recordings, evaluates val, test and the ood split (every variation
recording), and reports the per-phase errors ``<split>/group/<phase>/...`` of each window's
phase (the phase of most of its predicted frames).
"""

from __future__ import annotations

from collections import Counter

from prediflow.data.readers.handover_phases import PHASE_NAMES
from tests.conftest import compose_cfg
from tests.helpers import TINY_HANDOVER, write_handover_pickles


def test_one_handover_run_scores_every_phase_of_every_split(tmp_path) -> None:
    from prediflow.tasks.train import run

    root = write_handover_pickles(tmp_path / "data", n_normal=10, n_variation=3)
    cfg = compose_cfg(
        "train",
        [
            *TINY_HANDOVER,
            f"data.source.root={root}",
            f"paths.cache_dir={tmp_path / 'cache'}",
            f"paths.output_dir={tmp_path / 'out'}",
        ],
    )
    assert list(cfg.eval.splits) == ["val", "test", "ood"]
    metrics, objects = run(cfg)
    dm = objects["datamodule"]
    assert dm.event_names == PHASE_NAMES
    assert sorted(t.trial_id for t in dm.split_trials("ood")) == [
        f"motion_variation_{i}" for i in range(3)
    ]
    splits = Counter(t.split for t in dm.load_trials())
    assert splits == {"train": 7, "val": 2, "test": 1, "ood": 3}
    for split in ("val", "test", "ood"):
        groups = Counter(dm.groups(split))
        assert groups and set(groups) <= set(PHASE_NAMES)
        for phase in groups:
            assert metrics[split][f"group/{phase}/ade_median"] > 0, (split, phase)
        unseen = set(PHASE_NAMES) - set(groups)
        assert not any(f"group/{p}/ade_median" in metrics[split] for p in unseen)
