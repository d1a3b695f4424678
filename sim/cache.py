"""On-disk cache of renders: named numpy arrays under a content-hash key, bounded in size.

Folder: ``$ACTIVESTEREO_CACHE`` or ``~/.cache/activestereo``; an entry is
``<key[:2]>/<key>.v2.entry``. Size cap: ``$ACTIVESTEREO_CACHE_MAX_GB`` gigabytes (10^9 bytes;
``inf`` = no cap), default 4; after each write the least recently used entries are removed
until the cache fits. A hit sets the entry's mtime to now, so the mtime is its last use
(atime is not used: ``noatime`` mounts never update it). Entries this process has used are
evicted last, and once they alone fill the cap new renders are not stored (one notice): a run
larger than the cap keeps its first renders for its rerun instead of evicting each one just
before the rerun asks for it.

An entry (format 2) is ``ASCACHE\\x02`` + the sha256 of the rest + an ``np.savez_compressed``
archive of the arrays, the key they were stored under and a sha256 over the key and every
array's name, dtype, shape and bytes. zlib is lossless: every array comes back bit-exact (a
640x480 render with 7 patterns: 39.3 MB raw, 0.9 MB stored). Reading checks the magic and the
file's checksum before parsing, then the key and the arrays' checksum: an entry that cannot be
read (whatever np.load raises), fails a check, or is a folder is removed with one notice on
stderr and reported as a miss, never returned. Entries of other formats (format 1's
``<key>.npz``) are never read; they count towards the cap and are evicted and cleaned like the
others.

Writes go to a temporary file named after the host and process (``.<key>.<host>.<pid>.<token>
.tmp``), then ``os.replace``: two processes may share the folder, and an entry that vanishes
under a reader is a miss. The first use of a folder in a process removes temporaries left by
killed writers (this host, process gone; else older than 10 minutes). A folder that cannot be
read or written turns the cache off for the process (one notice); rendering goes on.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import re
import secrets
import shutil
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenes.limits import positive_env_number
from sim.io import HOST, atomic_write_bytes, process_running

__all__ = ["CACHE_FORMAT", "DEFAULT_MAX_GB", "ENV_CACHE", "ENV_CACHE_MAX_GB", "CacheFile",
           "CacheUsage", "RenderCache", "cache_key", "default_cache_dir", "default_max_bytes",
           "format_size", "resolve_cache"]

ENV_CACHE = "ACTIVESTEREO_CACHE"
ENV_CACHE_MAX_GB = "ACTIVESTEREO_CACHE_MAX_GB"
DEFAULT_MAX_GB = 4.0
CACHE_FORMAT = 2  # bump when the stored layout changes: entries of other formats are not read
ENTRY_SUFFIX = f".v{CACHE_FORMAT}.entry"
STALE_TEMP_S = 600.0  # a temporary file whose writer cannot be checked is left over after this
STALE_TEMP_OWN_HOST_S = 86400.0  # ... and one of a live PID on this host (the PID was reused)

_MAGIC = b"ASCACHE" + bytes([CACHE_FORMAT])
_DIGEST_BYTES = 32
_KEY_ARRAY = "__key__"
_CHECKSUM_ARRAY = "__checksum__"
_SUBDIR = re.compile(r"[0-9a-f]{2}")
_KEY = re.compile(r"[0-9a-f]{64}")  # a sha256 hex digest
_CURRENT_ENTRY = re.compile(r"[0-9a-f]{64}" + re.escape(ENTRY_SUFFIX))
_OTHER_ENTRY = re.compile(r"[0-9a-f]{64}(\.v[0-9]+\.entry|\.npz)")
_TEMPORARY = re.compile(r"\.[0-9a-f]{64}\..+\.tmp")

# per process: (folder, topic) of the notices given once, folders that cannot be read
# (the cache is off there) or written (no more writes), when each folder was first used (its
# temporaries swept then), and the entries this process read or stored in each folder (this
# run's: another process's use of the folder does not make an entry this run's)
_reported: set[tuple[str, str]] = set()
_unreadable: set[str] = set()
_unwritable: set[str] = set()
_opened: dict[str, float] = {}
_mine: dict[str, set[str]] = {}


def default_cache_dir() -> Path:
    """``$ACTIVESTEREO_CACHE`` if set, else ``$XDG_CACHE_HOME/activestereo`` (default
    ``~/.cache/activestereo``), beside numba's kernels (``numba/`` in it)."""
    env = os.environ.get(ENV_CACHE)
    if env:
        return Path(env).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "activestereo"


def default_max_bytes() -> float:
    """The size cap in bytes: ``$ACTIVESTEREO_CACHE_MAX_GB`` x 10^9 (``inf``: no cap), else
    4 GB; ValueError (one line) for a value that is not a number > 0."""
    gb = positive_env_number(
        ENV_CACHE_MAX_GB, lambda text: f"{ENV_CACHE_MAX_GB}={text!r} is not a size: set it to a "
                                       "number of gigabytes > 0 (e.g. 4, or inf for no cap), or "
                                       f"unset it for {DEFAULT_MAX_GB:g} GB")
    return DEFAULT_MAX_GB * 1e9 if gb is None else gb * 1e9


def format_size(n_bytes: float) -> str:
    """``n_bytes`` in decimal units: "512 B", "3.2 MB", "1.30 GB", "no cap" for inf."""
    if math.isinf(n_bytes):
        return "no cap"
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= size:
            value = n_bytes / size
            return f"{value:.2f} {unit}" if value < 10 else f"{value:.1f} {unit}"
    return f"{int(n_bytes)} B"


def _canon(obj):
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {"__array__": hashlib.sha256(a.tobytes()).hexdigest(), "dtype": str(a.dtype),
                "shape": list(a.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        return {str(k): _canon(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    if isinstance(obj, float):
        return repr(obj)
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot hash {type(obj).__name__} into a cache key")


def cache_key(parts: Mapping) -> str:
    """sha256 hex digest of ``parts`` (nested dicts/lists of numbers, strings and arrays)."""
    text = json.dumps(_canon(parts), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class _DamagedEntry(Exception):
    """An entry that fails a check; the message says which."""


def _checksum(key: str, arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 hex digest of the key and every array's name, dtype, shape and bytes."""
    h = hashlib.sha256(f"{key}|".encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _encode(key: str, arrays: Mapping[str, np.ndarray]) -> bytes:
    """The bytes of an entry holding ``arrays`` under ``key``."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays, **{_KEY_ARRAY: np.array(key),
                                          _CHECKSUM_ARRAY: np.array(_checksum(key, arrays))})
    payload = buf.getvalue()
    return _MAGIC + hashlib.sha256(payload).digest() + payload


def _decode(data: bytes, key: str) -> dict[str, np.ndarray]:
    """The arrays of an entry's bytes; _DamagedEntry when a check fails."""
    head = len(_MAGIC) + _DIGEST_BYTES
    if len(data) < head:
        raise _DamagedEntry(f"{len(data)} bytes, shorter than an entry's header")
    if data[:len(_MAGIC)] != _MAGIC:
        raise _DamagedEntry(f"not an entry of cache format {CACHE_FORMAT}")
    payload = memoryview(data)[head:]
    if hashlib.sha256(payload).digest() != data[len(_MAGIC):head]:
        raise _DamagedEntry("checksum mismatch")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        stored_key = str(arrays.pop(_KEY_ARRAY))
        stored_checksum = str(arrays.pop(_CHECKSUM_ARRAY))
    except Exception as exc:  # noqa: BLE001 - whatever np.load / zipfile raise: damaged
        raise _DamagedEntry(f"unreadable archive ({type(exc).__name__})") from None
    if stored_key != key:
        raise _DamagedEntry("it holds the render of another key")
    if stored_checksum != _checksum(key, arrays):
        raise _DamagedEntry("array checksum mismatch")
    return arrays


def _notice(root: Path, message: str, *, once: str | None = None) -> None:
    """One line on stderr; with ``once`` (a topic), at most one line per folder, topic and
    process."""
    if once is not None:
        if (str(root), once) in _reported:
            return
        _reported.add((str(root), once))
    from tqdm import tqdm  # keeps a progress bar on stderr whole

    tqdm.write(f"activestereo: render cache: {message}", file=sys.stderr)


def _remove(path: Path) -> bool:
    """Remove a file (or a folder standing in its place); False when it was already gone."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        return False
    except IsADirectoryError:
        shutil.rmtree(path)
    return True


def _temporary_is_stale(name: str, age_s: float) -> bool:
    """Whether a temporary file (its name and age in s) was left by a writer that is gone."""
    parts = name.split(".")  # "", key, host, pid, token, "tmp"
    if len(parts) == 6 and parts[2] == HOST and parts[3].isdigit():
        return age_s > STALE_TEMP_OWN_HOST_S or not process_running(int(parts[3]))
    return age_s > STALE_TEMP_S  # another host's, or another writer's naming


@dataclass(frozen=True)
class CacheFile:
    """A file in the cache folder: path, size (bytes), mtime (s since the epoch: an entry's
    last use) and kind: "entry" (this format), "other" (an entry of another format) or
    "temporary" (a write in progress or left over)."""

    path: Path
    size: int
    mtime: float
    kind: str


@dataclass(frozen=True)
class CacheUsage:
    """What the cache folder holds: entries of this format and of others (count, bytes),
    temporary files (count, bytes) and the cap (bytes, inf for none)."""

    root: Path
    entries: int
    entry_bytes: int
    other_entries: int
    other_bytes: int
    temporaries: int
    temporary_bytes: int
    max_bytes: float

    @property
    def total_bytes(self) -> int:
        """Bytes counted against the cap (entries of every format)."""
        return self.entry_bytes + self.other_bytes


class RenderCache:
    """A folder of checksummed, compressed entries with a size cap (least recently used go).

    ``max_bytes``: the cap in bytes (default :func:`default_max_bytes`).

    >>> cache = RenderCache("/tmp/c")            # doctest: +SKIP
    >>> cache.put(key, {"left": arr}); cache.get(key)["left"]   # doctest: +SKIP
    """

    def __init__(self, root: str | os.PathLike | None = None, *, max_bytes: float | None = None):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()
        self.max_bytes = default_max_bytes() if max_bytes is None else float(max_bytes)
        if not self.max_bytes >= 0:
            raise ValueError(f"max_bytes must be >= 0 bytes, got {max_bytes!r}")

    def path(self, key: str) -> Path:
        """Where the entry of ``key`` is stored."""
        if not isinstance(key, str) or not _KEY.fullmatch(key):
            raise ValueError(f"cache key must be a lowercase sha256 hex digest (cache_key), "
                             f"got {key!r}")
        return self.root / key[:2] / f"{key}{ENTRY_SUFFIX}"

    def _open(self) -> None:
        """On the first use of the folder in this process: note the time, remove left-over
        temporaries."""
        if str(self.root) not in _opened:
            _opened[str(self.root)] = time.time()
            with contextlib.suppress(OSError):
                self.sweep_temporaries()

    def _eviction_order(self, entries: list[CacheFile]) -> list[CacheFile]:
        """Entries in the order they go: those last used before this process first used the
        folder, least recently used first; then this run's own, newest first (a run that needs
        more than the cap keeps its first renders, which its rerun asks for first, instead of
        evicting each entry just before it is asked for again)."""
        mine = _mine.get(str(self.root), set())
        earlier = sorted((f for f in entries if f.path.name not in mine), key=lambda f: f.mtime)
        this_run = sorted((f for f in entries if f.path.name in mine), key=lambda f: -f.mtime)
        return earlier + this_run

    def get(self, key: str) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or None (missing, damaged and now removed, or the
        folder cannot be read)."""
        path = self.path(key)
        if str(self.root) in _unreadable:
            return None
        self._open()
        try:
            with open(path, "rb") as fh:
                stat = os.fstat(fh.fileno())
                data = fh.read()
        except FileNotFoundError:
            return None
        except IsADirectoryError:
            self._discard(path, "a folder", None)
            return None
        except OSError as exc:
            _unreadable.add(str(self.root))
            _unwritable.add(str(self.root))
            _notice(self.root, f"cannot read the folder {self.root} ({exc.strerror or exc}); "
                               "rendering goes on without the cache", once="unusable")
            return None
        try:
            arrays = _decode(data, key)
        except _DamagedEntry as exc:
            self._discard(path, str(exc), stat)
            return None
        with contextlib.suppress(OSError):
            os.utime(path)  # its last use, for the least-recently-used eviction
        _mine.setdefault(str(self.root), set()).add(path.name)
        return arrays

    def _discard(self, path: Path, reason: str, stat: os.stat_result | None) -> None:
        """Remove a damaged entry (unless another process has replaced it since it was read),
        with one notice."""
        try:
            now = os.lstat(path)
            if stat is not None and (now.st_ino, now.st_dev) != (stat.st_ino, stat.st_dev):
                return  # rewritten under us: the new entry is another process's, keep it
            _remove(path)
        except FileNotFoundError:
            pass
        except OSError as exc:
            _notice(self.root, f"damaged entry {path} ({reason}) cannot be removed "
                               f"({exc.strerror or exc}); it is rendered again",
                    once="undeletable")
            return
        _notice(self.root, f"removed damaged entry {path} ({reason}); it is rendered again")

    def put(self, key: str, arrays: Mapping[str, np.ndarray]) -> Path | None:
        """Store ``arrays`` under ``key`` atomically, then evict beyond the cap (least
        recently used first, see :meth:`evict`); returns the entry's path, or None when not
        stored (the folder cannot be written, or the cap is full of this run's entries)."""
        arrays = {str(k): np.asarray(v) for k, v in arrays.items()}
        for reserved in (_KEY_ARRAY, _CHECKSUM_ARRAY):
            if reserved in arrays:
                raise ValueError(f"{reserved!r} is a reserved array name")
        path = self.path(key)
        if str(self.root) in _unwritable:
            return None
        self._open()
        data = _encode(key, arrays)
        if len(data) > self.max_bytes:
            _notice(self.root, f"an entry of {format_size(len(data))} is larger than the cap "
                               f"({format_size(self.max_bytes)}, {ENV_CACHE_MAX_GB}): not "
                               "stored", once="too large")
            return None
        try:
            mine = _mine.get(str(self.root), set())
            this_run = [f for f in self.files() if f.kind != "temporary" and f.path != path
                        and f.path.name in mine]
        except OSError:
            this_run = []  # the write below tells
        if sum(f.size for f in this_run) + len(data) > self.max_bytes:
            _notice(self.root, f"the cap ({format_size(self.max_bytes)}) is full of this "
                               f"run's renders: later ones are not stored; {ENV_CACHE_MAX_GB} "
                               "raises it", once="full")
            return None
        try:
            if path.is_dir():  # a folder where the entry goes
                _remove(path)
            _write_atomic(path, data)
        except OSError as exc:
            _unwritable.add(str(self.root))
            where = f"{exc.filename}: " if exc.filename else ""
            _notice(self.root, f"cannot write to {self.root} ({where}{exc.strerror or exc}); "
                               "rendering goes on without storing renders", once="unusable")
            return None
        _mine.setdefault(str(self.root), set()).add(path.name)
        try:
            self.evict()
        except OSError as exc:
            _notice(self.root, f"cannot evict old entries ({exc.strerror or exc}); the cache "
                               f"may exceed its cap of {format_size(self.max_bytes)}",
                    once="eviction")
        return path

    def __contains__(self, key: str) -> bool:
        return self.path(key).is_file()

    def files(self) -> list[CacheFile]:
        """Every entry and temporary file in the folder (files that vanish while listed are
        left out; nothing else in the folder is listed)."""
        found = []
        try:
            subdirs = [d for d in os.scandir(self.root)
                       if _SUBDIR.fullmatch(d.name) and d.is_dir(follow_symlinks=False)]
        except (FileNotFoundError, NotADirectoryError):
            return found
        for subdir in subdirs:
            try:
                children = list(os.scandir(subdir.path))
            except (FileNotFoundError, NotADirectoryError):
                continue
            for child in children:
                if _CURRENT_ENTRY.fullmatch(child.name):
                    kind = "entry"
                elif _OTHER_ENTRY.fullmatch(child.name):
                    kind = "other"
                elif _TEMPORARY.fullmatch(child.name):
                    kind = "temporary"
                else:
                    continue
                try:
                    stat = child.stat(follow_symlinks=False)
                except FileNotFoundError:
                    continue
                found.append(CacheFile(Path(child.path), stat.st_size, stat.st_mtime, kind))
        return found

    def usage(self) -> CacheUsage:
        """Counts and bytes of what the folder holds."""
        files = self.files()

        def of(kind):
            chosen = [f for f in files if f.kind == kind]
            return len(chosen), sum(f.size for f in chosen)

        return CacheUsage(self.root, *of("entry"), *of("other"), *of("temporary"),
                          max_bytes=self.max_bytes)

    def sweep_temporaries(self) -> list[CacheFile]:
        """Remove temporaries left by writers that are gone; returns those removed."""
        now = time.time()
        removed = []
        for f in self.files():
            if f.kind == "temporary" and _temporary_is_stale(f.path.name, now - f.mtime):
                if _remove(f.path):
                    removed.append(f)
        return removed

    def evict(self, max_bytes: float | None = None, *, older_than_s: float | None = None,
              keep_this_run: bool = True) -> list[CacheFile]:
        """Remove entries until they total at most ``max_bytes`` (default the cap): the least
        recently used first, then (only when this run's own exceed it) this run's newest; and
        every entry unused for more than ``older_than_s`` seconds. ``keep_this_run=False``:
        plain least-recently-used order. Returns those removed."""
        cap = self.max_bytes if max_bytes is None else max_bytes
        entries = [f for f in self.files() if f.kind != "temporary"]
        entries = (self._eviction_order(entries) if keep_this_run
                   else sorted(entries, key=lambda f: f.mtime))
        total = sum(f.size for f in entries)
        cutoff = -math.inf if older_than_s is None else time.time() - older_than_s
        removed = []
        for f in entries:
            if total <= cap and f.mtime >= cutoff:
                continue
            if _remove(f.path):
                removed.append(f)
            total -= f.size  # gone either way
        return removed

    def clean(self, *, older_than_s: float | None = None,
              max_bytes: float | None = None) -> list[CacheFile]:
        """Remove every entry (no argument), or those unused for more than ``older_than_s``
        seconds, and/or the least recently used beyond ``max_bytes``; left-over temporaries
        go too. Returns what was removed."""
        removed = self.sweep_temporaries()
        if older_than_s is None and max_bytes is None:
            return removed + self.evict(0)
        return removed + self.evict(math.inf if max_bytes is None else max_bytes,
                                    older_than_s=older_than_s, keep_this_run=False)


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically through a temporary named after this host and
    process (``.KEY.HOST.PID.TOKEN.tmp``: :func:`_temporary_is_stale` reads it back)."""
    key = path.name.split(".", 1)[0]
    atomic_write_bytes(path, data,
                       tmp_name=f".{key}.{HOST}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def resolve_cache(cache) -> RenderCache | None:
    """``True`` -> default folder, ``False``/``None`` -> no cache, a path -> that folder,
    a :class:`RenderCache` -> itself."""
    if cache is None or cache is False:
        return None
    if cache is True:
        return RenderCache()
    if isinstance(cache, RenderCache):
        return cache
    if isinstance(cache, (str, os.PathLike)):
        return RenderCache(cache)
    raise ValueError(f"cache must be True, False, a folder path or a RenderCache, got "
                     f"{type(cache).__name__}")
