"""Load any dataset by its ``conf/data/<name>.yaml`` name, building or reading its on-disk cache.

A data config names a *source*: a ``_target_`` callable returning ``list[Trial]`` (the simulator,
or one of the readers in :mod:`prediflow.data.sources`). The trials are cached in the Trial format
(:mod:`prediflow.data.trial`) under ``<cache_dir>/<name>-<key>``, where the key hashes the source
config, so a changed config never reads a stale cache, and scripts, notebooks and training all see
the same trials.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
from pathlib import Path
from typing import Any

from prediflow.data.trial import Trial, load_trial_dir, save_trial_dir

log = logging.getLogger(__name__)

#: Bump when a source's output changes for the same config (invalidates caches).
CACHE_VERSION = 1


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


def code_digest(target: str) -> str:
    """Hash of the source code that produces a dataset (the ``_target_``'s module or package).

    A cache built by an older simulator or reader is then never mistaken for a current one.
    """
    import importlib

    module_name = target.rsplit(".", 1)[0]
    try:
        module = importlib.import_module(module_name)
    except ImportError:
        return "unknown"
    path = Path(getattr(module, "__file__", "") or "")
    if not path.is_file():
        return "unknown"
    # A reader module of this folder is hashed alone; a sub-package (the simulator) as a whole,
    # except the modules it lists in ANALYSIS_MODULES (plots, probes: they generate nothing).
    here = Path(__file__).resolve().parent
    if path.resolve().parent == here:
        files = [path]
    else:
        skip = set(getattr(module, "ANALYSIS_MODULES", ()))
        files = [f for f in sorted(path.parent.glob("*.py")) if f.name not in skip]
    digest = hashlib.sha1()
    for f in files:
        digest.update(f.name.encode() + f.read_bytes())
    return digest.hexdigest()[:12]


def source_key(source: Any) -> str:
    """Stable short hash of a source config, the cache version and the producing code."""
    source = _plain(source)
    code = code_digest(str(source.get("_target_", ""))) if isinstance(source, dict) else ""
    blob = json.dumps({"v": CACHE_VERSION, "code": code, "source": source}, sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def load_source(
    source: Any, cache_dir: str | Path | None, name: str, key: str | None = None
) -> list[Trial]:
    """Instantiate a source config, reading or writing its cache.

    Args:
        source: mapping with ``_target_`` and the callable's keyword arguments.
        cache_dir: cache root; ``None`` disables caching.
        name: dataset name used in the cache folder.
        key: the cache key (default: :func:`source_key` of ``source`` now); callers that must
            see one dataset for their whole life pass the key they computed once.

    Returns:
        The trials, each with its split set.
    """
    from hydra.utils import instantiate

    source = _plain(source)
    if not isinstance(source, dict) or "_target_" not in source:
        raise ValueError(
            f"data.source of {name!r} must be a mapping with a _target_, got {source!r}"
        )
    if cache_dir is None:
        return list(instantiate(source))
    folder = Path(cache_dir) / f"{name}-{key or source_key(source)}"
    if (folder / "manifest.json").is_file():
        log.info("reading cached trials from %s", folder)
        return load_trial_dir(folder)
    log.info("building dataset %s (cache: %s)", name, folder)
    trials = list(instantiate(source))
    folder.parent.mkdir(parents=True, exist_ok=True)
    # Write into a temporary sibling and rename: an interrupted build never leaves a cache that
    # looks complete.
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    try:
        save_trial_dir(trials, tmp)
        (tmp / "source.json").write_text(json.dumps(source, indent=1, sort_keys=True))
        try:
            tmp.rename(folder)
        except OSError:  # another process finished first: keep its copy
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return load_trial_dir(folder) if (folder / "manifest.json").is_file() else trials


def compose_data_cfg(name: str, overrides: list[str] | None = None):  # noqa: ANN201 - DictConfig
    """Compose ``conf/data/<name>.yaml`` (with the defaults it needs) outside a Hydra app."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if not (conf_dir() / "data" / f"{name}.yaml").is_file():
        known = sorted(p.stem for p in (conf_dir() / "data").glob("*.yaml"))
        raise ValueError(f"unknown dataset {name!r}; known: {known}")
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=[f"data={name}", *(overrides or [])])
    return cfg.data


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
