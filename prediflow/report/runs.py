"""Load finished run directories and aggregate seeds.

Every finished training or evaluation job writes one ``metrics.json`` (its format, keys and
version: :mod:`prediflow.report.schema`). :func:`load_runs` finds them recursively under a
multirun directory, following symlinked run folders (e.g. a folder of links to the runs to
compare; each real run counts once), and :func:`group_runs` merges the seeds of one
configuration into a :class:`RunGroup` whose numbers are mean ± sample standard deviation
(``ddof=1``) over seeds.

Metric values are addressed by flat keys ``<section>/<name>``: ``test/ade_best``,
``val/fde_median``, ``baselines/predictor/ade_best``, ``timing/total_s``.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from prediflow.report.schema import METRICS_FILE, MetricsFileError, read_metrics

log = logging.getLogger(__name__)

REQUIRED_SECTIONS = ("test", "config")

PREDICTOR_NAMES = {
    "swiftdiff": "SwiftDiff",
    "transfusion": "TransFusion",
    "humanmac": "HumanMAC",
    "dlow": "DLow",
}
# How each predictor is trained unless ``predictor.train.mode`` says otherwise.
DEFAULT_TRAIN_MODE = {"swiftdiff": "distill"}
# Predictors whose own net, or whose distillation teacher, is a diffusion model with a
# ``prediction`` parameterisation (eps unless configured otherwise).
DIFFUSION_LINEAGE = ("transfusion", "humanmac", "swiftdiff")
# (refiner, robot_cond) -> the paper's name for the refiner.
REFINER_NAMES = {
    ("flow", True): "PrediFlow",
    ("flow", False): "Stoch. Refiner",
    ("det", True): "Det. Interaction-aware Refiner",
    ("det", False): "Det. Refiner",
    ("gcn", True): "GCN Refiner (robot)",
    ("gcn", False): "GCN Refiner",
    ("meanflow", True): "MeanFlow Refiner (robot)",
    ("meanflow", False): "MeanFlow Refiner",
    ("energy", True): "Energy Refiner (robot)",
    ("energy", False): "Energy Refiner",
}
# Config keys that differ between seeds of one experiment and so do not split groups.
SEED_KEYS = ("seed", "predictor_seed")
# Provenance, not configuration: a re-evaluation of a checkpoint names the file it read.
PROVENANCE_KEYS = ("ckpt",)
# Config keys that newer runs record and older ones lack (stop 22: train_mode, prediction;
# stop 23: the networks' widths). A run without one is taken to match the one group that agrees
# with it on everything else (:func:`group_runs`).
LATER_KEYS = ("train_mode", "prediction", "predictor_latent", "teacher_latent")


@dataclass(frozen=True)
class Run:
    """One finished job.

    Attributes:
        path: the run directory (the folder holding ``metrics.json``).
        config: the ``config`` block (refiner, robot_cond, agg, predictor, seed, n, m, n_steps).
        metrics: the whole parsed ``metrics.json``.
    """

    path: Path
    config: dict[str, Any]
    metrics: dict[str, Any]

    @property
    def name(self) -> str:
        """Readable row name, e.g. ``SwiftDiff + PrediFlow``."""
        return run_name(self.config)

    def flat(self) -> dict[str, float]:
        """All numeric values under flat ``section/name`` keys (``config`` excluded)."""
        return flatten_numeric({k: v for k, v in self.metrics.items() if k != "config"})


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation of one number over ``n`` seeds (std 0 for one seed)."""

    mean: float
    std: float = 0.0
    n: int = 1


@dataclass
class RunGroup:
    """All seeds of one configuration.

    Attributes:
        name: readable, unique row name.
        config: the shared config (seed keys removed).
        runs: the member runs.
        stats: flat key -> :class:`Stat` over the runs that report the key.
    """

    name: str
    config: dict[str, Any]
    runs: list[Run]
    stats: dict[str, Stat] = field(default_factory=dict)

    @property
    def seeds(self) -> list[Any]:
        """The seeds of the member runs (``None`` where a run has none)."""
        return [r.config.get("seed") for r in self.runs]

    def get(self, key: str) -> Stat | None:
        """The aggregate of ``key`` (e.g. ``test/ade_best``), or None if no run reports it."""
        return self.stats.get(key)

    def has_prefix(self, prefix: str) -> bool:
        """Whether any key starts with ``prefix`` (e.g. ``baselines/predictor/``)."""
        return any(k.startswith(prefix) for k in self.stats)


def predictor_name(config: Mapping[str, Any]) -> str:
    """Display name of the run's predictor (``swiftdiff`` -> ``SwiftDiff``)."""
    key = str(config.get("predictor", "predictor"))
    return PREDICTOR_NAMES.get(key.lower(), key)


def default_train_mode(config: Mapping[str, Any]) -> str:
    """How the run's predictor is trained unless configured otherwise (``data`` or ``distill``)."""
    return DEFAULT_TRAIN_MODE.get(str(config.get("predictor", "")).lower(), "data")


def default_prediction(config: Mapping[str, Any]) -> str | None:
    """The diffusion parameterisation a predictor-only run learnt with by default (eps), or None.

    SwiftDiff inherits its teacher's when distilled and has none when trained on data.
    """
    pred = str(config.get("predictor", "")).lower()
    if pred not in DIFFUSION_LINEAGE:
        return None
    if pred == "swiftdiff" and config.get("train_mode", "distill") != "distill":
        return None
    return "eps"


def refiner_name(config: Mapping[str, Any]) -> str | None:
    """Paper name of the run's refiner, or None for a predictor-only run."""
    refiner = config.get("refiner") or "none"
    refiner = str(refiner).lower()
    if refiner == "none":
        return None
    robot = bool(config.get("robot_cond", False))
    return REFINER_NAMES.get(
        (refiner, robot), f"{refiner} refiner" + (" (robot)" if robot else "")
    )


def run_name(config: Mapping[str, Any]) -> str:
    """Readable row name: ``SwiftDiff``, ``SwiftDiff + PrediFlow``, ``... (agg=all)``."""
    ref = refiner_name(config)
    name = predictor_name(config) if ref is None else f"{predictor_name(config)} + {ref}"
    # A predictor trained another way than its default (SwiftDiff on data) is another row.
    mode = config.get("train_mode")
    if mode is not None and mode != default_train_mode(config):
        name += f" (trained on {mode})"
    # The v and x0 parameterisations are options of the diffusion predictors (and teachers).
    prediction = config.get("prediction")
    if ref is None and prediction is not None and prediction != default_prediction(config):
        whose = "teacher" if str(config.get("predictor")).lower() == "swiftdiff" else "prediction"
        name += f" ({prediction}-{whose})"
    # Mean aggregation is the paper's default; only the other strategy is spelled out.
    if ref is not None and str(config.get("agg", "mean")) != "mean":
        name += f" (agg={config['agg']})"
    return name


def flatten_numeric(d: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """Flatten nested dicts to ``a/b/c`` keys, keeping finite-or-NaN ints and floats only."""
    out: dict[str, float] = {}
    for key, value in d.items():
        flat_key = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_numeric(value, prefix=f"{flat_key}/"))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[flat_key] = float(value)
    return out


def read_run(path: Path) -> Run:
    """Parse one ``metrics.json``.

    Args:
        path: the ``metrics.json`` file.

    Returns:
        The :class:`Run` of its directory.

    Raises:
        MetricsFileError: if the file is not valid JSON, not an object, of a newer format
            version (:func:`prediflow.report.schema.read_metrics`), or lacks ``test`` or
            ``config``; the message names the file.
    """
    data = read_metrics(path)
    missing = [s for s in REQUIRED_SECTIONS if not isinstance(data.get(s), dict)]
    if missing:
        raise MetricsFileError(
            f"{path}: missing section(s) {missing} (is the run unfinished?); "
            "use skip_unfinished=True / --skip-unfinished to ignore it"
        )
    config = dict(data["config"])
    if str(config.get("refiner") or "none").lower() == "none":
        # Runs written before ``train_mode`` was recorded (train.py's refiner=none runs before
        # stop 22 too) used the predictor's default route.
        config.setdefault("train_mode", default_train_mode(config))
        # ... and before ``prediction`` was recorded, every diffusion predictor was an ε-model.
        if config.get("prediction") is None:
            config["prediction"] = default_prediction(config)
    return Run(path=path.parent, config=config, metrics=data)


def find_metrics_files(root: str | Path) -> list[Path]:
    """Every ``metrics.json`` under ``root``, following symlinked folders, sorted by path.

    ``Path.rglob`` does not descend into symlinked directories (Python < 3.13), so a folder of
    links to runs would look empty. Here each directory is entered once by its real path, so a
    link back to an ancestor ends the walk instead of looping, and a run reachable both directly
    and through a link is listed once, under the first path in sorted order. Paths are kept as
    reached (through the link), not resolved.

    Args:
        root: a directory.

    Returns:
        The ``metrics.json`` paths (files or links to files), sorted.
    """
    root = Path(root)
    seen_dirs: set[str] = set()
    found: dict[str, Path] = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=True):
        real = os.path.realpath(dirpath)
        if real in seen_dirs:
            dirnames[:] = []
            continue
        seen_dirs.add(real)
        dirnames.sort()  # walk in sorted order, so the first path to a shared run is stable
        if METRICS_FILE in filenames:
            path = Path(dirpath) / METRICS_FILE
            found.setdefault(os.path.realpath(path), path)
    return sorted(found.values())


def load_runs(root: str | Path, skip_unfinished: bool = False) -> list[Run]:
    """Find and parse every ``metrics.json`` under ``root`` (recursively, sorted by path).

    Symlinked run folders are followed (:func:`find_metrics_files`).

    Args:
        root: a multirun directory, a single run directory, or a ``metrics.json`` file.
        skip_unfinished: log a warning and skip unreadable or partial files instead of raising.

    Returns:
        The runs found (possibly empty).

    Raises:
        FileNotFoundError: if ``root`` does not exist.
        MetricsFileError: on an unreadable or partial file, unless ``skip_unfinished``.
    """
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"no such run directory: {root}")
    files = [root] if root.is_file() else find_metrics_files(root)
    runs = []
    for f in files:
        try:
            runs.append(read_run(f))
        except MetricsFileError as err:
            if not skip_unfinished:
                raise
            log.warning("skipping %s", err)
    return runs


def _stat(values: list[float]) -> Stat:
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return Stat(mean, std, n)


def _shared_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """The config without seed and provenance keys; a ``None`` value counts as absent."""
    drop = SEED_KEYS + PROVENANCE_KEYS
    return {k: v for k, v in config.items() if k not in drop and v is not None}


def _config_key(config: Mapping[str, Any]) -> str:
    return json.dumps(_shared_config(config), sort_keys=True, default=str)


def _one_per_seed(members: list[Run]) -> list[Run]:
    """Keep the first run of each seed: the same config and seed evaluated twice (e.g. the
    predictor-only row of a refiner sweep and of a predictor sweep) is one result, not two."""
    seen: dict[Any, Run] = {}
    for run in members:
        seed = run.config.get("seed")
        if seed in seen:
            log.info(
                "%s repeats config and seed of %s: keeping the earlier run",
                run.path,
                seen[seed].path,
            )
            continue
        seen[seed] = run
    return list(seen.values())


def group_runs(runs: Iterable[Run]) -> list[RunGroup]:
    """Merge runs whose configs differ only in the seed; aggregate every numeric key.

    Row names are made unique: groups sharing a name get the differing config values appended,
    e.g. ``SwiftDiff + PrediFlow (n_steps=4)``.

    Args:
        runs: parsed runs.

    Returns:
        One :class:`RunGroup` per distinct config, in first-seen order.
    """
    runs = list(runs)
    by_key: dict[str, list[Run]] = {}
    for run in runs:
        by_key.setdefault(_config_key(run.config), []).append(run)
    order = {id(r): i for i, r in enumerate(runs)}
    groups = []
    for members in _merge_older_runs(by_key).values():
        # The first run is the home group's, whose config is the most complete: it names the
        # group. Members then keep their first-seen order.
        config = _shared_config(members[0].config)
        members = _one_per_seed(sorted(members, key=lambda r: order[id(r)]))
        flats = [r.flat() for r in members]
        keys = dict.fromkeys(k for f in flats for k in f)  # ordered union
        stats = {k: _stat([f[k] for f in flats if k in f]) for k in keys}
        groups.append(RunGroup(run_name(config), config, members, stats))
    _disambiguate(groups)
    return groups


def configs_match(a: Mapping[str, Any], b: Mapping[str, Any], ignore: Iterable[str] = ()) -> bool:
    """Whether two run configs name the same experiment, apart from the keys in ``ignore``.

    A key of :data:`LATER_KEYS` that one config lacks (a run older than the key) is not a
    difference; every other key must be equal (absent equals absent).
    """
    skip = set(ignore)
    for key in set(a) | set(b):
        if key in skip or (key in LATER_KEYS and (key not in a or key not in b)):
            continue
        if a.get(key) != b.get(key):
            return False
    return True


def _merge_older_runs(by_key: dict[str, list[Run]]) -> dict[str, list[Run]]:
    """Move each group that lacks some of :data:`LATER_KEYS` into the one most complete group
    that agrees with it on every other key and on the later keys it has. With none, or several
    that disagree with each other, it stays apart: runs that cannot be matched are not guessed
    together.

    Args:
        by_key: config key -> runs, as :func:`group_runs` builds it.

    Returns:
        The same runs, grouped; first-seen order of the groups kept. Each list starts with its
        home group's runs (the most complete config); the runs moved in follow.
    """
    configs = {key: _shared_config(members[0].config) for key, members in by_key.items()}

    def fits(small: Mapping[str, Any], big: Mapping[str, Any]) -> bool:
        """``big`` records more of the later keys and agrees with ``small`` on all it has."""
        return small.keys() < big.keys() and configs_match(small, big)

    merged = {key: list(members) for key, members in by_key.items()}
    for key in sorted(configs, key=lambda k: len(configs[k])):
        homes = [other for other in merged if fits(configs[key], configs[other])]
        tops = [h for h in homes if not any(fits(configs[h], configs[o]) for o in homes)]
        if len(tops) == 1:
            log.info(
                "%s: runs without %s counted with the runs that record them",
                by_key[key][0].path,
                ", ".join(k for k in LATER_KEYS if k not in configs[key]),
            )
            merged[tops[0]].extend(merged.pop(key))
    return dict(merged)


def _disambiguate(groups: list[RunGroup]) -> None:
    by_name: dict[str, list[RunGroup]] = {}
    for g in groups:
        by_name.setdefault(g.name, []).append(g)
    for same in by_name.values():
        if len(same) < 2:
            continue
        keys = sorted({k for g in same for k in g.config})
        differing = [
            k
            for k in keys
            if len({json.dumps(g.config.get(k), default=str) for g in same}) > 1
            # a later-recorded key that some run lacks names no difference (LATER_KEYS)
            and not (k in LATER_KEYS and any(k not in g.config for g in same))
        ]
        for g in same:
            tag = ", ".join(f"{k}={g.config.get(k)}" for k in differing)
            g.name = f"{g.name} ({tag})"
