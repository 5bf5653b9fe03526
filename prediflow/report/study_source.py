"""Find and open a sweep's Optuna study (read only).

A sweep run with ``hydra/sweeper=optuna`` (``docs/sweeps.md``) leaves
``<sweep dir>/optimization_results.yaml``, which names its study (``study_name``) and storage
(``storage``); :func:`find_study` reads them, or, when the file lacks the storage, takes it
from the sweep's saved Hydra config (``multirun.yaml``, else a job's ``.hydra/``).
:func:`load_study` opens it with Optuna's Python API (:func:`optuna.load_study`) and never
creates a storage: a mistyped file path is an error, not an empty study.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

RESULTS_FILE = "optimization_results.yaml"
JOURNAL = "journal://"
SQLITE = "sqlite:///"


class StudyError(ValueError):
    """A study that cannot be found or read (the message says what to pass instead)."""


@dataclass(frozen=True)
class StudySource:
    """Where a sweep's study lives.

    Attributes:
        storage: the Optuna storage URL (``sqlite:///...``, ``journal://...``, another RDB URL).
        study_name: the study's name in it.
        objectives: the objective names in the order of the study's values (may be empty).
        origin: where storage and name were read, for messages.
    """

    storage: str
    study_name: str
    objectives: list[str] = field(default_factory=list)
    origin: str = ""


def _load_yaml(path: Path) -> Any:
    """A YAML file as plain Python (None if unreadable)."""
    from omegaconf import OmegaConf

    try:
        return OmegaConf.load(path)
    except Exception as err:  # a torn or foreign file: the caller says what is missing
        log.warning("cannot read %s: %s", path, err)
        return None


def _select(cfg: Any, key: str) -> str | None:
    """``cfg[key]`` resolved to a string, or None when missing or unresolvable here."""
    from omegaconf import OmegaConf

    try:
        value = OmegaConf.select(cfg, key, throw_on_missing=False)
    except Exception:  # e.g. ${hydra:...} outside a Hydra app
        return None
    return None if value is None else str(value)


def sweep_settings(root: Path) -> tuple[str | None, str | None, str]:
    """``(storage, study_name, origin)`` from a sweep's saved Hydra config.

    ``<root>/multirun.yaml`` (what Hydra's launchers save in the sweep dir) first, else the
    first job folder's ``.hydra/config.yaml`` merged with its ``.hydra/hydra.yaml``.
    """
    from omegaconf import OmegaConf

    candidates: list[tuple[Any, str]] = []
    multirun = root / "multirun.yaml"
    if multirun.is_file():
        candidates.append((_load_yaml(multirun), str(multirun)))
    for hydra_yaml in sorted(root.glob("*/.hydra/hydra.yaml")):
        parts = [_load_yaml(hydra_yaml.with_name("config.yaml")), _load_yaml(hydra_yaml)]
        parts = [p for p in parts if p is not None]
        if parts:
            candidates.append((OmegaConf.merge(*parts), str(hydra_yaml.parent)))
            break
    for cfg, origin in candidates:
        if cfg is None:
            continue
        storage = _select(cfg, "hydra.sweeper.storage")
        name = _select(cfg, "hydra.sweeper.study_name")
        if storage or name:
            return storage, name, origin
    return None, None, ""


def find_study(
    root: str | Path, storage: str | None = None, study_name: str | None = None
) -> StudySource | None:
    """The study of a sweep dir, or None when it has none (no results file, no options).

    Args:
        root: the sweep dir (``hydra.sweep.dir``).
        storage: ``--study-storage``: overrides the results file and the Hydra config.
        study_name: ``--study-name``: overrides them too.

    Raises:
        StudyError: a study is named but its storage or name cannot be found (an in-memory
            study, ``hydra.sweeper.storage=null``, has no trials to read).
    """
    root = Path(root)
    results_path = root / RESULTS_FILE
    results = _load_yaml(results_path) if results_path.is_file() else None
    if results is None and storage is None and study_name is None:
        return None
    objectives: list[str] = []
    origin = "the command line"
    if results is not None:
        origin = str(results_path)
        objectives = [str(o) for o in (results.get("objectives") or [])]
        storage = storage or _select(results, "storage")
        study_name = study_name or _select(results, "study_name")
    if storage is None or study_name is None:
        hydra_storage, hydra_name, where = sweep_settings(root)
        storage, study_name = storage or hydra_storage, study_name or hydra_name
        origin = where or origin
    if not storage or storage == "None":
        raise StudyError(
            f"{root}: the study has no storage (hydra.sweeper.storage=null keeps it in memory, "
            "so its trials are gone); pass --study-storage URL --study-name NAME"
        )
    if not study_name:
        raise StudyError(f"{root}: no study name found; pass --study-name NAME")
    return StudySource(storage, study_name, objectives, origin)


def _storage(url: str) -> Any:
    """A read-side Optuna storage for ``url``; refuses file storages that do not exist.

    (Optuna would create an empty sqlite database or journal file for a mistyped path.)
    """
    if url.startswith(JOURNAL):
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        path = Path(url[len(JOURNAL) :])
        if not path.is_file():
            raise StudyError(f"journal file {path} (storage {url}) does not exist")
        return JournalStorage(JournalFileBackend(str(path)))
    if url.startswith(SQLITE):
        path = Path(url[len(SQLITE) :].split("?", 1)[0])
        if not path.is_file():
            raise StudyError(
                f"sqlite file {path} (storage {url}) does not exist; a relative path is read "
                "from the folder you launched the sweep from, so run the report there or pass "
                "--study-storage sqlite:////absolute/path/optuna.db"
            )
    return url


def load_study(source: StudySource) -> Any:
    """The :class:`optuna.Study` of ``source`` (read only).

    Raises:
        StudyError: the storage is missing, or holds no study of that name (the message lists
            the names it holds).
    """
    import optuna

    storage = _storage(source.storage)
    try:
        return optuna.load_study(study_name=source.study_name, storage=storage)
    except KeyError:
        names = optuna.get_all_study_names(storage)
        raise StudyError(
            f"storage {source.storage} has no study {source.study_name!r} "
            f"(it holds: {', '.join(names) or 'none'}); pass --study-name NAME"
        ) from None
