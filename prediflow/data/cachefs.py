"""Small file-system helpers for caches that survive crashes, corruption and concurrent runs.

- :func:`atomic_file` / :func:`atomic_write_bytes` / :func:`atomic_write_text`: write a file so
  that readers see either the old content or the complete new one, never a half-written file
  (a temporary file in the same directory, flushed and fsynced, then ``os.replace``).
- :func:`sha256_file` / :func:`sha256_bytes`: content checksums (hex digests).
- :func:`write_checksums` / :func:`verify_checksums`: a ``checksums.json`` recording the sha256
  and size of the files of a cache folder, and the check that finds a missing, truncated or
  corrupt one.
- :func:`cache_lock`: an inter-process lock on ``<path>.lock`` (``filelock``), so that of two
  processes building the same cache the second waits and then reads the first one's result.

Example::

    with cache_lock(path):
        if not path.is_file():
            atomic_write_bytes(path, build())
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import filelock

#: Seconds :func:`cache_lock` waits for another process by default (override with the
#: ``PREDIFLOW_LOCK_TIMEOUT`` environment variable, in seconds; negative: wait forever).
DEFAULT_LOCK_TIMEOUT_S = 3600.0

#: Name of the file :func:`write_checksums` writes into a cache folder.
CHECKSUMS_FILE = "checksums.json"

_CHUNK = 1 << 20


# ------------------------------------------------------------------------------ atomic writes
def _fsync_dir(folder: Path) -> None:
    """Flush a directory entry (the rename) to disk, where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on directories
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(path: str | Path, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on a clean exit it replaces ``path`` atomically.

    The temporary file lies in the same directory (so the final ``os.replace`` never crosses a
    file system) and is flushed and fsynced before the rename. If the block raises, the
    temporary file is removed and ``path`` is left as it was.

    Args:
        path: the destination file (its directory is created if needed).
        mode: ``"wb"`` (bytes) or ``"w"`` (text, UTF-8).

    Yields:
        The open temporary file to write to.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_file: mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_file`).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    with atomic_file(path, "wb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_file`).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


# ------------------------------------------------------------------------------ checksums
def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's content, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def write_checksums(folder: str | Path, names: Iterable[str] | None = None) -> dict[str, dict]:
    """Record the sha256 and size of files of ``folder`` in ``folder/checksums.json``.

    Write it last, once every other file is complete: a folder whose checksums file exists and
    verifies is then known to be whole.

    Args:
        folder: the cache folder.
        names: file names relative to ``folder`` (default: every regular file in it but the
            checksums file itself and hidden temporary files).

    Returns:
        The recorded ``{name: {"sha256": ..., "size": ...}}``.
    """
    folder = Path(folder)
    if names is None:
        names = sorted(
            p.name
            for p in folder.iterdir()
            if p.is_file() and p.name != CHECKSUMS_FILE and not p.name.startswith(".")
        )
    entries = {
        name: {"sha256": sha256_file(folder / name), "size": (folder / name).stat().st_size}
        for name in names
    }
    atomic_write_text(folder / CHECKSUMS_FILE, json.dumps(entries, indent=1, sort_keys=True))
    return entries


def verify_checksums(folder: str | Path) -> str | None:
    """Check a folder against its ``checksums.json``.

    Returns:
        ``None`` when every recorded file is present with its recorded size and sha256,
        otherwise a one-line description naming the first bad file (or the missing or
        unreadable checksums file).
    """
    folder = Path(folder)
    record = folder / CHECKSUMS_FILE
    if not folder.is_dir():
        return f"folder {folder} does not exist"
    try:
        entries = json.loads(record.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return f"{CHECKSUMS_FILE} is missing (an incomplete or pre-checksum cache)"
    except (OSError, ValueError) as err:
        return f"{CHECKSUMS_FILE} is unreadable ({err})"
    if not isinstance(entries, dict) or not entries:
        return f"{CHECKSUMS_FILE} lists no files"
    for name, want in sorted(entries.items()):
        path = folder / name
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            return f"{name} is missing"
        if size != want.get("size"):
            return f"{name} has {size} bytes, {want.get('size')} expected (truncated?)"
        if sha256_file(path) != want.get("sha256"):
            return f"{name} does not match its sha256 (corrupt)"
    return None


# ------------------------------------------------------------------------------ locking
class CacheLockTimeout(filelock.Timeout):
    """Raised when :func:`cache_lock` waited ``timeout`` seconds in vain; names the lock file."""

    def __init__(self, lock_file: str, timeout: float | None = None) -> None:
        super().__init__(lock_file)
        self.timeout = timeout

    def __str__(self) -> str:
        waited = "" if self.timeout is None else f" after {self.timeout:g} s"
        return (
            f"gave up waiting{waited} for the cache lock {self.lock_file}: another process is "
            "building the same cache (or hangs). Wait for it, or stop it; if no such process "
            "runs (e.g. a lock left on a network file system), delete the lock file. Set "
            "PREDIFLOW_LOCK_TIMEOUT (seconds) to wait longer."
        )


class _CacheFileLock(filelock.FileLock):
    """A :class:`filelock.FileLock` whose timeout raises :class:`CacheLockTimeout`."""

    def acquire(self, *args: Any, **kwargs: Any) -> Any:
        """As :meth:`filelock.FileLock.acquire`, raising :class:`CacheLockTimeout`."""
        try:
            return super().acquire(*args, **kwargs)
        except CacheLockTimeout:
            raise
        except filelock.Timeout as err:
            raise CacheLockTimeout(str(self.lock_file), self.timeout) from err


def lock_path(path: str | Path) -> Path:
    """The lock file guarding ``path``: ``<path>.lock``, a sibling (never inside a folder)."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


def default_lock_timeout() -> float:
    """``PREDIFLOW_LOCK_TIMEOUT`` (seconds) if set, else :data:`DEFAULT_LOCK_TIMEOUT_S`."""
    value = os.environ.get("PREDIFLOW_LOCK_TIMEOUT")
    if not value:
        return DEFAULT_LOCK_TIMEOUT_S
    try:
        return float(value)
    except ValueError as err:
        raise ValueError(
            f"PREDIFLOW_LOCK_TIMEOUT must be a number of seconds, got {value!r}"
        ) from err


def cache_lock(path: str | Path, timeout: float | None = None) -> filelock.FileLock:
    """An inter-process lock guarding the cache file or folder ``path``.

    Use it as a context manager around "check, build if missing, write". The lock file is
    ``<path>.lock`` (its directory is created). The lock is released when the block exits or
    the holding process dies. Each call returns a new lock: a second one on the same path waits
    even in the same process, so do not nest them.

    Args:
        path: the cache file or folder to guard.
        timeout: seconds to wait for another holder (default :func:`default_lock_timeout`,
            one hour; negative: wait forever).

    Returns:
        A :class:`filelock.FileLock`; acquiring it raises :class:`CacheLockTimeout` (a
        :class:`filelock.Timeout`) naming the lock file when ``timeout`` runs out.
    """
    lock = lock_path(path)
    lock.parent.mkdir(parents=True, exist_ok=True)
    wait = default_lock_timeout() if timeout is None else timeout
    return _CacheFileLock(str(lock), timeout=wait)
