"""Load any dataset by its ``conf/data/<name>.yaml`` name, building or reading its on-disk cache.

A data config names a *source*: a ``_target_`` callable returning ``list[Trial]`` (the simulator,
or one of the readers in :mod:`prediflow.data.readers`). The trials are cached in the Trial format
(:mod:`prediflow.data.trial`) under ``<cache_dir>/<name>-<key>``, where the key
(:func:`source_key`) hashes :data:`CACHE_VERSION`, the source's declared version
(:func:`source_version`) and the source config: a changed config or a bumped version never reads
a stale cache, an edited docstring or refactored reader keeps it, and scripts, notebooks and
training all see the same trials. An option added to a source later is left out of the key
while it has the value that reproduces the older output (:func:`neutral_options`), so adding it
to a data config changes no key. A source that moved keeps its first dotted path in the key
(:data:`MOVED_SOURCES`), so caches and model files written before the move still match.

The cache heals itself: every file of a cache folder has its sha256 in ``checksums.json``
(written last); a folder with a missing, truncated or corrupt file is reported (WARNING), deleted
and rebuilt. Building happens under an inter-process lock (``<folder>.lock``), so of two runs
starting on a cold cache the second waits and reads the first one's trials.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from prediflow.data.cachefs import atomic_write_text, cache_lock, verify_checksums, write_checksums
from prediflow.data.trial import Trial, load_trial_dir, save_trial_dir

log = logging.getLogger(__name__)

#: Version of the cache layout (2: ``checksums.json``; keys no longer hash source code).
#: A source whose output changes for the same config bumps its own version instead
#: (see :func:`source_version`).
CACHE_VERSION = 2

#: Sources whose dotted path moved: old ``_target_`` -> new one. A config naming the old path
#: (a user's own data YAML, a stored run config) instantiates the new one, and the cache key
#: hashes the *old* path for both, so dataset caches, predictor caches and the data signature of
#: model files written before the move keep matching. Add an entry when a source moves; never
#: remove one. (Issue #18 split ``prediflow.data.sources`` into :mod:`prediflow.data.readers`.)
MOVED_SOURCES: dict[str, str] = {
    "prediflow.data.sources.read_npz": "prediflow.data.readers.npz.read_npz",
    "prediflow.data.sources.read_handover": "prediflow.data.readers.handover.read_handover",
    "prediflow.data.sources.read_bvh": "prediflow.data.readers.bvh.read_bvh",
    "prediflow.data.sources.read_kth": "prediflow.data.readers.kth.read_kth",
}
_FIRST_PATHS = {new: old for old, new in MOVED_SOURCES.items()}

_warned_unversioned: set[str] = set()


def current_target(target: str) -> str:
    """The dotted path a source ``_target_`` names today (old paths via :data:`MOVED_SOURCES`)."""
    return MOVED_SOURCES.get(target, target)


def key_target(target: str) -> str:
    """The dotted path a source is hashed under in :func:`source_key`: its first one."""
    target = current_target(target)
    return _FIRST_PATHS.get(target, target)


def conf_dir() -> Path:
    """The repository's ``conf/`` directory (the package is installed in editable mode)."""
    return Path(__file__).resolve().parents[2] / "conf"


def _plain(cfg: Any) -> Any:
    """Turn an OmegaConf node (or plain mapping) into JSON-ready builtins."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(cfg, DictConfig | ListConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        pass
    return cfg


def _declared_version(module: Any, name: str) -> int | str | None:
    """The version ``module`` declares for its callable ``name``, if any."""
    versions = getattr(module, "SOURCE_VERSIONS", None)
    if isinstance(versions, dict) and name in versions:
        return versions[name]
    return getattr(module, "SOURCE_VERSION", None)


def source_version(target: str) -> int | str | None:
    """The data version a source callable declares (part of the cache key and data signature).

    Bump it whenever the callable's output changes for the same config; nothing else (comments,
    docstrings, refactoring) invalidates caches or model files. Looked up, first hit wins:

    1. a ``source_version`` attribute of the callable itself;
    2. ``SOURCE_VERSIONS[<callable name>]`` in the module the ``_target_`` names (several
       sources in one module);
    3. ``SOURCE_VERSION`` in that module (e.g. the simulator package ``prediflow.data.sim``, or
       each reader module of :mod:`prediflow.data.readers`);
    4. 2 and 3 in the module that defines the callable, if it is another one.

    Args:
        target: the dotted ``_target_`` path, e.g. ``"prediflow.data.sim.simulate_study"``
            (a moved one is looked up at its :func:`current_target`).

    Returns:
        The declared version, or ``None`` (logged once as a WARNING) when none is declared or
        the module cannot be imported (instantiating the source then reports why).
    """
    module_name, _, name = current_target(target).rpartition(".")
    try:
        module = importlib.import_module(module_name)
    except (ImportError, ValueError):
        return None
    fn = getattr(module, name, None)
    version = getattr(fn, "source_version", None)
    if version is None:
        version = _declared_version(module, name)
    home = sys.modules.get(getattr(fn, "__module__", None) or "")
    if version is None and home is not None and home is not module:
        version = _declared_version(home, name)
    if version is None and target not in _warned_unversioned:
        _warned_unversioned.add(target)
        log.warning(
            "source %s declares no SOURCE_VERSION: its cache key and data signature follow its "
            "config only; declare one (see prediflow.data.catalog.source_version) and bump it "
            "whenever its output changes",
            target,
        )
    return version


def neutral_options(target: str) -> dict[str, Any]:
    """Options of a source that are left out of its key while they have these values.

    A source module declares ``SOURCE_NEUTRAL_OPTIONS = {<callable name>: {option: value}}`` for
    options added after its caches existed, each with the value that gives the output the
    source had before the option: at that value the option changes nothing, so the key (and the
    data signature of model files) stays the one of configs without it.

    Args:
        target: the dotted ``_target_`` path (a moved one is looked up at its current path).

    Returns:
        ``{option: neutral value}``; empty when none are declared or the module cannot be
        imported.
    """
    module_name, _, name = current_target(target).rpartition(".")
    try:
        module = importlib.import_module(module_name)
    except (ImportError, ValueError):
        return {}
    declared = getattr(module, "SOURCE_NEUTRAL_OPTIONS", None)
    options = declared.get(name) if isinstance(declared, dict) else None
    return dict(options) if isinstance(options, dict) else {}


def source_key(source: Any) -> str:
    """Stable short hash of the cache version, the source's declared version and its config.

    The ``_target_`` is hashed as its :func:`key_target`, so an old and a new path of a moved
    source (:data:`MOVED_SOURCES`) give one key, the key it had before the move. Options at
    their :func:`neutral_options` value are not hashed.
    """
    source = _plain(source)
    target = str(source.get("_target_", "")) if isinstance(source, dict) else ""
    if isinstance(source, dict) and "_target_" in source:
        neutral = neutral_options(target)
        source = {k: v for k, v in source.items() if not (k in neutral and _same(v, neutral[k]))}
        source = {**source, "_target_": key_target(target)}
    blob = json.dumps(
        {"v": CACHE_VERSION, "source_version": source_version(target), "source": source},
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def _same(value: Any, neutral: Any) -> bool:
    """``value == neutral``, keeping booleans apart from numbers (``0`` is not ``False``)."""
    if isinstance(value, bool) or isinstance(neutral, bool):
        return type(value) is type(neutral) and value == neutral
    return value == neutral


def _instantiate(source: dict) -> list[Trial]:
    """Call the source (the one place a dataset is generated or read from raw files)."""
    from hydra.utils import instantiate

    return list(instantiate({**source, "_target_": current_target(str(source["_target_"]))}))


def _read_cache(folder: Path) -> tuple[list[Trial] | None, str | None]:
    """The trials of a verified cache folder, or ``None`` and what is wrong with it."""
    problem = verify_checksums(folder)
    if problem is not None:
        return None, problem
    try:
        return load_trial_dir(folder), None
    except (FileNotFoundError, ValueError) as err:
        return None, str(err)


def _remove(path: Path) -> None:
    """Delete a file or folder (whatever a damaged cache left behind)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _build_cache(source: dict, folder: Path, name: str) -> list[Trial]:
    """Generate the trials and publish them as ``folder`` (call under the folder's lock)."""
    for stale in folder.parent.glob(f".{folder.name}-*"):  # left by a killed build
        _remove(stale)
    log.info("building dataset %s (cache: %s)", name, folder)
    trials = _instantiate(source)
    # Write into a temporary sibling and rename: an interrupted build never leaves a cache that
    # looks complete, and checksums.json, written last, vouches for every file.
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    try:
        save_trial_dir(trials, tmp)
        atomic_write_text(tmp / "source.json", json.dumps(source, indent=1, sort_keys=True))
        write_checksums(tmp)
        tmp.rename(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return load_trial_dir(folder)


def load_source(
    source: Any, cache_dir: str | Path | None, name: str, key: str | None = None
) -> list[Trial]:
    """Instantiate a source config, reading or writing its cache.

    A valid cache is read; a damaged one (a file missing, truncated or corrupt) is reported as a
    WARNING naming the folder and the file, deleted and rebuilt. Building holds the folder's
    lock (:func:`~prediflow.data.cachefs.cache_lock`): a concurrent process waits, then reads.

    Args:
        source: mapping with ``_target_`` and the callable's keyword arguments.
        cache_dir: cache root; ``None`` disables caching (the source is called every time).
        name: dataset name used in the cache folder.
        key: the cache key (default: :func:`source_key` of ``source`` now); callers that must
            see one dataset for their whole life pass the key they computed once.

    Returns:
        The trials, each with its split set.
    """
    source = _plain(source)
    if not isinstance(source, dict) or "_target_" not in source:
        raise ValueError(
            f"data.source of {name!r} must be a mapping with a _target_, got {source!r}"
        )
    if cache_dir is None:
        return _instantiate(source)
    folder = Path(cache_dir) / f"{name}-{key or source_key(source)}"
    if folder.is_dir():  # the common case, without waiting for the lock
        trials, _ = _read_cache(folder)
        if trials is not None:
            log.info("reading cached trials from %s", folder)
            return trials
    folder.parent.mkdir(parents=True, exist_ok=True)
    with cache_lock(folder):
        if folder.exists():
            trials, problem = _read_cache(folder)
            if trials is not None:  # another process built it while we waited
                log.info("reading cached trials from %s", folder)
                return trials
            log.warning(
                "dataset cache %s is damaged (%s): deleting it and rebuilding", folder, problem
            )
            _remove(folder)
        return _build_cache(source, folder, name)


def known_datasets() -> list[str]:
    """The dataset names this repository can build: the stems of ``conf/data/*.yaml``."""
    return sorted(p.stem for p in (conf_dir() / "data").glob("*.yaml"))


def compose_data_cfg(name: str, overrides: list[str] | None = None):  # noqa: ANN201 - DictConfig
    """Compose ``conf/data/<name>.yaml`` (with the defaults it needs) from this repository.

    Inside a running Hydra app of this repository (its search path is ``conf/``) it composes
    there, leaving the app's Hydra state alone; outside one it initialises Hydra for the call.

    Raises:
        ValueError: ``name`` is not one of :func:`known_datasets`.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if name not in known_datasets():
        raise ValueError(f"unknown dataset {name!r}; known: {known_datasets()}")
    overrides = [f"data={name}", *(overrides or [])]
    if GlobalHydra.instance().is_initialized():
        return compose("train", overrides=overrides).data
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose("train", overrides=overrides).data


def load_trials(name: str, **overrides: Any) -> list[Trial]:
    """Load a dataset by config name, e.g. ``load_trials("hrc_sim_tiny")``.

    Args:
        name: a file stem in ``conf/data/``.
        **overrides: values overriding keys of that data config, e.g.
            ``load_trials("hrc_sim", cache_dir="/tmp/c")`` or ``source={"seed": 3}`` (nested
            mappings are merged).

    Returns:
        The dataset's trials (cached on disk after the first call).
    """
    from omegaconf import OmegaConf

    cfg = compose_data_cfg(name)
    if overrides:
        cfg = OmegaConf.merge(cfg, OmegaConf.create(overrides))
    return load_source(cfg.source, cfg.get("cache_dir"), cfg.name)
