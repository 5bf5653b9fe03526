"""Fingerprint the results of run directories: are two trees of runs byte-identical?

A refactor must not change what a run computes for the same seed. This script hashes what a
run produced, leaving out what legitimately differs between two executions (wall time, timing,
paths, the device string):

- every tensor of every model file (``*.pt`` read with ``weights_only=True``), by key path, and
  separately its other values (the stored config);
- every number of ``metrics.json`` except ``timing``, ``wall_s`` and ``config.device``;
- every array of every ``.npz`` (simulated trials, caches);
- every loss/metric column of each ``csv/metrics.csv`` (not time columns).

    python scripts/fingerprint.py RUN_OR_TREE [...] > before.txt
    ... refactor ...
    python scripts/fingerprint.py RUN_OR_TREE [...] > after.txt
    diff before.txt after.txt          # empty: byte-identical

Each line is ``<relative path>[:<key>] <sha256 prefix>``; files are found recursively and listed
as ``<argument's name>/<path below it>``, and the current directory is spelt ``<here>`` in
stored paths, so two trees at different places compare (run it from each tree's root).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

#: metrics.json keys that differ between two identical computations.
VOLATILE_KEYS = frozenset({"timing", "wall_s", "device", "cpu_hours", "started", "finished"})
#: metrics.csv columns that are clocks, not results.
VOLATILE_COLUMNS = frozenset({"time", "wall_s", "step_time", "epoch_time", "timestamp"})


def _digest(data: bytes) -> str:
    """First 16 hex digits of the SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()[:16]


def tensor_items(obj: Any, prefix: str = "", here: str = "") -> Iterator[tuple[str, bytes, bool]]:
    """``(key path, bytes, is a tensor)`` of every value nested in ``obj``, in sorted order;
    the directory ``here`` is spelt ``<here>`` in strings."""
    if isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        head = f"{t.dtype}{tuple(t.shape)}".encode()
        yield prefix, head + t.reshape(-1).view(torch.uint8).numpy().tobytes(), True
    elif isinstance(obj, dict):
        for key in sorted(obj, key=str):
            yield from tensor_items(obj[key], f"{prefix}/{key}", here)
    elif isinstance(obj, list | tuple):
        for i, item in enumerate(obj):
            yield from tensor_items(item, f"{prefix}[{i}]", here)
    else:
        text = repr(obj.replace(here, "<here>") if isinstance(obj, str) and here else obj)
        yield prefix, text.encode(), False


def strip_volatile(obj: Any, here: str = "") -> Any:
    """``obj`` (parsed JSON) without the keys of :data:`VOLATILE_KEYS`, at any depth, and with
    the directory ``here`` spelt ``<here>`` in every string (run paths differ between trees)."""
    if isinstance(obj, dict):
        return {k: strip_volatile(v, here) for k, v in obj.items() if k not in VOLATILE_KEYS}
    if isinstance(obj, list):
        return [strip_volatile(v, here) for v in obj]
    if isinstance(obj, str) and here:
        return obj.replace(here, "<here>")
    return obj


def fingerprint_model(path: Path) -> tuple[str, str]:
    """Digests of the model file ``path``: (its tensors, its other values such as the config).

    Two digests, so that a change of how a config is spelt (a key moved between groups) shows as
    a metadata difference while the weights stay provably identical.
    """
    state = torch.load(path, map_location="cpu", weights_only=True)
    weights, meta = hashlib.sha256(), hashlib.sha256()
    for key, data, is_tensor in tensor_items(state, here=str(Path.cwd())):
        (weights if is_tensor else meta).update(key.encode() + b"\0" + data)
    return weights.hexdigest()[:16], meta.hexdigest()[:16]


def fingerprint_npz(path: Path) -> str:
    """Digest of every array of an ``.npz`` file (read with ``allow_pickle=False``)."""
    h = hashlib.sha256()
    with np.load(path, allow_pickle=False) as data:
        for key in sorted(data.files):
            a = np.ascontiguousarray(data[key])
            h.update(f"{key}{a.dtype}{a.shape}".encode() + a.tobytes())
    return h.hexdigest()[:16]


def fingerprint_metrics(path: Path) -> str:
    """Digest of ``metrics.json`` without its volatile keys."""
    data = strip_volatile(json.loads(path.read_text()), str(Path.cwd()))
    return _digest(json.dumps(data, sort_keys=True).encode())


def fingerprint_csv(path: Path) -> str:
    """Digest of the non-clock columns of a Lightning ``metrics.csv``."""
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    keep = sorted(k for k in (rows[0] if rows else {}) if k not in VOLATILE_COLUMNS)
    lines = [",".join(row.get(k, "") for k in keep) for row in rows]
    return _digest("\n".join([",".join(keep), *lines]).encode())


def fingerprint_tree(root: Path) -> list[str]:
    """One line per result file under ``root`` (or ``root`` itself when it is a file)."""
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
    base = root.parent
    lines = []
    for path in files:
        rel = path.relative_to(base).as_posix()
        if "wandb" in path.parts or path.name.endswith(".lock"):
            continue
        if path.suffix == ".pt":
            weights, meta = fingerprint_model(path)
            lines += [f"{rel}:tensors {weights}", f"{rel}:meta {meta}"]
        elif path.suffix == ".npz":
            lines.append(f"{rel} {fingerprint_npz(path)}")
        elif path.name == "metrics.json":
            lines.append(f"{rel} {fingerprint_metrics(path)}")
        elif path.name == "metrics.csv":
            lines.append(f"{rel} {fingerprint_csv(path)}")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Print the fingerprints of each tree; exit 1 when a tree holds no result file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", nargs="+", type=Path, help="run directories or trees of them")
    args = parser.parse_args(argv)
    status = 0
    for root in args.roots:
        if not root.exists():
            print(f"fingerprint: {root} does not exist", file=sys.stderr)
            status = 1
            continue
        lines = fingerprint_tree(root)
        if not lines:
            print(
                f"fingerprint: no result file under {root}",
                file=sys.stderr,
            )
            status = 1
        print("\n".join(lines))
    return status


if __name__ == "__main__":
    sys.exit(main())
