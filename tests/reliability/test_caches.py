"""Caches that heal: damaged dataset / multimodal caches, concurrency, data identity.

The sources here are stubs (a few small random trials) so that every test runs in seconds; each
call of a stub leaves a marker file, which counts how often the dataset was really built.
"""

from __future__ import annotations

import importlib
import json
import logging
import os
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from prediflow.data.cachefs import (
    CHECKSUMS_FILE,
    CacheLockTimeout,
    atomic_file,
    atomic_write_bytes,
    cache_lock,
    sha256_file,
    verify_checksums,
    write_checksums,
)
from prediflow.data.catalog import (
    MOVED_SOURCES,
    compose_data_cfg,
    conf_dir,
    current_target,
    load_source,
    neutral_options,
    source_key,
    source_version,
)
from prediflow.data.datamodule import HRCDataModule, read_mm_cache
from prediflow.data.trial import Skeleton, Trial, trials_digest

REPO = Path(__file__).resolve().parents[2]
STUB = "tests.reliability.test_caches.stub_source"
SKEL = Skeleton("stick", ("root", "a", "b"), (-1, 0, 1))
OFFSET_ENV = "PREDIFLOW_TEST_STUB_OFFSET"

#: The stub's data version (as the simulator and the readers declare theirs).
SOURCE_VERSION = 1


def stub_source(
    marker_dir: str, n: int = 6, T: int = 240, seed: int = 0, delay: float = 0.0
) -> list[Trial]:
    """A source callable: ``n`` random trials; leaves one marker file per call.

    ``PREDIFLOW_TEST_STUB_OFFSET`` (if set) shifts the human positions: content that changes
    while the config stays the same.
    """
    markers = Path(marker_dir)
    markers.mkdir(parents=True, exist_ok=True)
    (markers / f"{os.getpid()}-{uuid.uuid4().hex}").touch()
    time.sleep(delay)
    rng = np.random.default_rng(seed)
    offset = float(os.environ.get(OFFSET_ENV, "0"))
    return [
        Trial(
            human=np.cumsum(rng.normal(scale=0.01, size=(T, 3, 3)), axis=0) + offset,
            fps=60.0,
            skeleton=SKEL,
            trial_id=f"t{i}",
            subject=f"s{i % 2}",
            split=("train", "val", "test")[i % 3],
            robot=rng.normal(size=(T, 2, 3)),
            robot_name="arm",
            keypoint_names=("base", "tip"),
        )
        for i in range(n)
    ]


# ------------------------------------------------------------------------------ helpers
def stub_cfg(tmp: Path, **kwargs: object) -> dict:
    """A source config of :func:`stub_source` counting its calls under ``tmp/markers``."""
    return {"_target_": STUB, "marker_dir": str(tmp / "markers"), **kwargs}


def builds(tmp: Path) -> int:
    """How often the stub source ran."""
    folder = tmp / "markers"
    return len(list(folder.iterdir())) if folder.is_dir() else 0


def make_dm(source: dict, cache_dir: Path | None) -> HRCDataModule:
    """A data module over the stub source (default 0.5 s / 2 s windows at 60 Hz)."""
    return HRCDataModule(
        name="stub",
        source=source,
        cache_dir=None if cache_dir is None else str(cache_dir),
        fps=60.0,
        n_joints=3,
        n_keypoints=2,
        samples_per_epoch=8,
        stride_seconds=0.25,
    )


def assert_same_trials(a: list[Trial], b: list[Trial]) -> None:
    """Same trials, value for value."""
    assert trials_digest(a) == trials_digest(b)
    assert [t.trial_id for t in a] == [t.trial_id for t in b]


def warnings_of(caplog: pytest.LogCaptureFixture) -> list[str]:
    """The WARNING messages captured so far."""
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]


def run_python(code: str, timeout: float = 120.0) -> subprocess.Popen:
    """Start ``python -c code`` in the repository root (so ``tests`` is importable)."""
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


# ------------------------------------------------------------------------------ cachefs
def test_atomic_write_replaces_whole_files_and_leaves_no_temp(tmp_path) -> None:
    path = tmp_path / "sub" / "blob.bin"
    atomic_write_bytes(path, b"old")
    with pytest.raises(RuntimeError), atomic_file(path) as f:
        f.write(b"half a new fi")
        raise RuntimeError("killed mid-write")
    assert path.read_bytes() == b"old"
    atomic_write_bytes(path, b"new content")
    assert path.read_bytes() == b"new content"
    assert sorted(p.name for p in path.parent.iterdir()) == ["blob.bin"]
    import hashlib

    assert sha256_file(path) == hashlib.sha256(b"new content").hexdigest()


def test_verify_checksums_names_the_bad_file(tmp_path) -> None:
    for name in ("a.bin", "b.bin"):
        (tmp_path / name).write_bytes(os.urandom(1000))
    assert verify_checksums(tmp_path) is not None  # no checksums.json yet: not vouched for
    write_checksums(tmp_path)
    assert verify_checksums(tmp_path) is None
    (tmp_path / "b.bin").write_bytes((tmp_path / "b.bin").read_bytes()[:500])
    assert "b.bin" in verify_checksums(tmp_path)
    (tmp_path / "a.bin").unlink()
    assert "a.bin" in verify_checksums(tmp_path)


def test_cache_lock_timeout_names_the_lock_file(tmp_path) -> None:
    target = tmp_path / "data-abc"
    with (
        cache_lock(target, timeout=5),
        pytest.raises(CacheLockTimeout, match=r"data-abc\.lock"),
        cache_lock(target, timeout=0.2),
    ):
        pass
    with cache_lock(target, timeout=0.2):  # released: free again
        pass


# ------------------------------------------------------------------------------ trial cache
def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


DAMAGES = {
    "truncated-trial": ("t1.npz", _truncate),
    "corrupt-trial": ("t1.npz", _flip_byte),
    "deleted-trial": ("t2.npz", Path.unlink),
    "deleted-manifest": ("manifest.json", Path.unlink),
    "deleted-checksums": (CHECKSUMS_FILE, Path.unlink),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_damaged_trial_cache_warns_and_rebuilds_once(tmp_path, caplog, damage) -> None:
    src = stub_cfg(tmp_path)
    first = load_source(src, tmp_path / "cache", "stub")
    folder = tmp_path / "cache" / f"stub-{source_key(src)}"
    assert (folder / CHECKSUMS_FILE).is_file() and builds(tmp_path) == 1
    name, hurt = DAMAGES[damage]
    hurt(folder / name)
    with caplog.at_level(logging.WARNING, logger="prediflow.data.catalog"):
        again = load_source(src, tmp_path / "cache", "stub")
    assert builds(tmp_path) == 2
    msgs = [m for m in warnings_of(caplog) if "damaged" in m]
    assert len(msgs) == 1 and folder.name in msgs[0] and name in msgs[0], msgs
    assert_same_trials(first, again)
    # Healed: the next run reads the rebuilt cache without a warning or another build.
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="prediflow.data.catalog"):
        assert_same_trials(first, load_source(src, tmp_path / "cache", "stub"))
    assert builds(tmp_path) == 2 and not [m for m in warnings_of(caplog) if "damaged" in m]
    assert verify_checksums(folder) is None


def test_leftover_temp_folder_of_a_killed_build_is_cleaned(tmp_path) -> None:
    src = stub_cfg(tmp_path)
    cache = tmp_path / "cache"
    stale = cache / f".stub-{source_key(src)}-killed"
    stale.mkdir(parents=True)
    (stale / "t0.npz").write_bytes(b"partial")
    load_source(src, cache, "stub")
    assert not stale.exists()


# ------------------------------------------------------------------------------ data module
@pytest.mark.parametrize("cached", [False, True], ids=["no-cache-dir", "cold-cache"])
def test_source_instantiated_once_per_module(tmp_path, cached) -> None:
    dm = make_dm(stub_cfg(tmp_path), tmp_path / "cache" if cached else None)
    dm.prepare_data()  # as train.py / evaluate.py / Lightning's fit do, then setup
    dm.setup()
    dm.setup("fit")
    dm.signature()
    dm.multimodal("val")
    assert builds(tmp_path) == 1
    if cached:  # a second module (the next run) reads the cache: no build at all
        again = make_dm(stub_cfg(tmp_path), tmp_path / "cache")
        again.prepare_data()
        again.setup()
        assert builds(tmp_path) == 1
        assert again.signature() == dm.signature()


def _mm_truncate(path: Path, n: int) -> None:
    _truncate(path)


def _mm_random(path: Path, n: int) -> None:
    path.write_bytes(np.random.default_rng(0).bytes(path.stat().st_size))


def _mm_tampered(path: Path, n: int) -> None:
    """A well-formed npz whose indices were changed behind its checksum."""
    with np.load(path) as z:
        flat, offsets, digest = z["flat"], z["offsets"], z["sha256"]
    np.savez(path, flat=(flat + 1) % n, offsets=offsets, sha256=digest)


@pytest.mark.parametrize(
    "hurt", [_mm_truncate, _mm_random, _mm_tampered], ids=lambda f: f.__name__
)
def test_damaged_multimodal_cache_warns_and_rebuilds(tmp_path, caplog, hurt) -> None:
    cache = tmp_path / "cache"
    dm = make_dm(stub_cfg(tmp_path), cache)
    dm.setup()
    index = dm.multimodal("test")
    (path,) = cache.glob("stub-mm-*.npz")
    n = len(index)
    assert n > 2 and read_mm_cache(path, n)[0] is not None
    hurt(path, n)
    fresh = make_dm(stub_cfg(tmp_path), cache)
    fresh.setup()
    with caplog.at_level(logging.WARNING, logger="prediflow.data.datamodule"):
        again = fresh.multimodal("test")
    msgs = [m for m in warnings_of(caplog) if "multimodal" in m]
    assert len(msgs) == 1 and path.name in msgs[0], msgs
    assert all(np.array_equal(a, b) for a, b in zip(index, again, strict=True))
    assert read_mm_cache(path, n)[0] is not None  # rewritten whole
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]  # no temp files left


# ------------------------------------------------------------------------------ concurrency
_CHILD = """
    import sys, time
    from pathlib import Path
    import tests.reliability.test_caches  # the stub source: imported before the race starts
    from prediflow.data.catalog import load_source
    from prediflow.data.trial import trials_digest

    src, cache, barrier, me = {src!r}, {cache!r}, Path({barrier!r}), {me!r}
    (barrier / f"ready-{{me}}").touch()
    while not (barrier / "go").exists():
        time.sleep(0.01)
    print("DIGEST", trials_digest(load_source(src, cache, "stub")))
"""


def test_two_processes_on_a_cold_cache_build_once(tmp_path) -> None:
    src = stub_cfg(tmp_path, delay=1.0)  # a slow build: the second process arrives meanwhile
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    code = dict(src=src, cache=str(tmp_path / "cache"), barrier=str(barrier))
    procs = [run_python(_CHILD.format(me=i, **code)) for i in range(2)]
    deadline = time.monotonic() + 120
    while len(list(barrier.glob("ready-*"))) < 2 and time.monotonic() < deadline:
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
        time.sleep(0.05)
    (barrier / "go").touch()
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    digests = {line for out, _ in outs for line in out.splitlines() if line.startswith("DIGEST")}
    assert len(digests) == 1, outs
    assert builds(tmp_path) == 1


# ------------------------------------------------------------------------------ data identity
def test_every_configured_source_declares_a_version() -> None:
    for yaml in sorted((conf_dir() / "data").glob("*.yaml")):
        target = OmegaConf.load(yaml).get("source", {}).get("_target_")
        if target is not None:  # hrc_sim_tiny inherits hrc_sim's
            assert source_version(target) is not None, f"{yaml.name}: {target}"


def test_source_key_follows_the_declared_version_not_the_code(tmp_path, monkeypatch) -> None:
    # A real module file, edited as a developer would: a docstring and a comment change nothing;
    # only bumping the declared version (or the config) gives a new key.
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = f"toysrc_{uuid.uuid4().hex[:8]}"
    path = tmp_path / f"{mod}.py"
    body = 'SOURCE_VERSION = {v}\n\n\ndef make(n=1):\n    """{doc}"""\n    return [n]\n'
    path.write_text(body.format(v=1, doc="Make toys."))
    module = importlib.import_module(mod)
    src = {"_target_": f"{mod}.make", "n": 2}
    key = source_key(src)
    path.write_text("# reformatted\n" + body.format(v=1, doc="Make toys, documented better."))
    importlib.reload(module)
    assert source_key(src) == key
    path.write_text(body.format(v=2, doc="Make toys."))
    importlib.reload(module)
    assert source_key(src) != key
    assert source_key(dict(src, n=3)) != key


# Keys of these configs as the code before the readers moved (commit 2247bed, when they lived in
# prediflow.data.sources) computed them: dataset caches, predictor caches and the data signature
# of model files written then hash them, so they must never change.
_ROOT = "some/folder"
_KEYS_BEFORE_THE_MOVE = {
    "read_npz": ("npz", "afbd8218be50"),
    "read_handover": ("handover", "58287b929bb6"),
    "read_bvh": ("bvh", "2862e137b263"),
    "read_kth": ("kth", "0a299d017360"),
}


@pytest.mark.parametrize("reader", sorted(_KEYS_BEFORE_THE_MOVE))
def test_moved_readers_keep_the_keys_they_had(reader: str) -> None:
    module, key = _KEYS_BEFORE_THE_MOVE[reader]
    old = f"prediflow.data.sources.{reader}"
    new = f"prediflow.data.readers.{module}.{reader}"
    assert MOVED_SOURCES[old] == new
    assert source_key({"_target_": old, "root": _ROOT}) == key
    assert source_key({"_target_": new, "root": _ROOT}) == key
    assert source_version(old) == source_version(new) == 1
    assert source_key({"_target_": new, "root": "other/folder"}) != key


# Keys of the composed data=handover source (PREDIFLOW_HANDOVER unset) before the reader had
# variation_split, phases and phase_window_seconds (commit a708933): caches and model files
# written then hash them.
_HANDOVER_KEYS_BEFORE_THE_PHASES = {
    (): "7e9d980a0431",
    ("include_variation=true",): "17e5e5a8646c",
}


def test_handover_options_added_later_keep_the_keys_at_their_neutral_values(monkeypatch) -> None:
    monkeypatch.delenv("PREDIFLOW_HANDOVER", raising=False)

    def key(*overrides: str) -> str:
        data = compose_data_cfg("handover", [f"data.source.{o}" for o in overrides])
        return source_key(data.source)

    for overrides, pinned in _HANDOVER_KEYS_BEFORE_THE_PHASES.items():
        assert key(*overrides) == pinned
        assert key(*overrides, "variation_split=mixed", "phases=false") == pinned
    assert neutral_options("prediflow.data.sources.read_handover") == {
        "variation_split": "mixed",
        "phases": False,
        "phase_window_seconds": 0.5,
    }
    others = {
        key("include_variation=true", "variation_split=ood"),
        key("phases=true"),
        key("phases=true", "phase_window_seconds=0.25"),
    }
    assert len(others | set(_HANDOVER_KEYS_BEFORE_THE_PHASES.values())) == 5
    assert neutral_options("prediflow.data.readers.npz.read_npz") == {}  # declares none


def test_moved_sources_name_importable_readers_and_no_shim_module() -> None:
    for old, new in MOVED_SOURCES.items():
        module, _, name = new.rpartition(".")
        assert callable(getattr(importlib.import_module(module), name)), new
        assert source_version(new) is not None, new
        assert current_target(old) == new and current_target(new) == new
    with pytest.raises(ImportError):  # the mapping is the one way in, not a re-exporting module
        importlib.import_module("prediflow.data.sources")


def test_a_config_naming_a_reader_by_its_old_path_reads_the_same_data(tmp_path) -> None:
    from prediflow.data.trial import save_trial_dir

    root = tmp_path / "trials"
    save_trial_dir(stub_source(str(tmp_path / "markers")), root)
    old = make_dm({"_target_": "prediflow.data.sources.read_npz", "root": str(root)}, None)
    new = make_dm({"_target_": "prediflow.data.readers.npz.read_npz", "root": str(root)}, None)
    assert old.source_key == new.source_key
    assert old.signature() == new.signature()  # a model file trained on either loads with both
    cache = tmp_path / "cache"
    src = {"_target_": "prediflow.data.sources.read_npz", "root": str(root)}
    assert_same_trials(load_source(src, cache, "npz"), load_trials_of(root))
    assert [p.name for p in cache.iterdir() if not p.name.endswith(".lock")] == [
        f"npz-{source_key(src)}"
    ]


def load_trials_of(root: Path) -> list[Trial]:
    """The trials of a Trial directory, read with the reader's current path, uncached."""
    return load_source(
        {"_target_": "prediflow.data.readers.npz.read_npz", "root": str(root)}, None, "npz"
    )


def test_the_simulator_key_does_not_read_its_source_files(monkeypatch) -> None:
    src = {"_target_": "prediflow.data.sim.simulate_study", "n_trials": 2, "seed": 0}
    key = source_key(src)

    def no_reading(self: Path, *args: object, **kwargs: object) -> bytes:
        raise AssertionError(f"source_key read {self}")

    monkeypatch.setattr(Path, "read_bytes", no_reading)
    monkeypatch.setattr(Path, "read_text", no_reading)
    assert source_key(src) == key
    assert source_key(dict(src, seed=1)) != key


def test_signature_follows_the_generated_content(tmp_path, monkeypatch) -> None:
    base = make_dm(stub_cfg(tmp_path), None)
    signature = base.signature()
    monkeypatch.setenv(OFFSET_ENV, "0.5")  # same config, other trials
    shifted = make_dm(stub_cfg(tmp_path), None)
    assert base.source_key == shifted.source_key
    assert shifted.signature() != signature
    assert base.signature() == signature  # fixed for a module's life
    monkeypatch.delenv(OFFSET_ENV)
    assert make_dm(stub_cfg(tmp_path, seed=1), None).signature() != signature
    assert make_dm(stub_cfg(tmp_path), None).signature() == signature


def test_signature_is_stable_across_processes_and_caches(tmp_path) -> None:
    src, cache = stub_cfg(tmp_path), tmp_path / "cache"
    in_memory = make_dm(src, None).signature()
    child = run_python(
        f"""
        from pathlib import Path
        from tests.reliability.test_caches import make_dm
        print("SIG", make_dm({src!r}, Path({str(cache)!r})).signature())
        """
    )
    out, err = child.communicate(timeout=120)
    assert child.returncode == 0, err
    assert f"SIG {in_memory}" in out.splitlines()  # built and cached by another process
    assert make_dm(src, cache).signature() == in_memory  # read back from that cache
    assert builds(tmp_path) == 2  # the in-memory module and the child: the read built nothing
    (record,) = cache.glob("stub-*/source.json")
    assert json.loads(record.read_text())["_target_"] == STUB
