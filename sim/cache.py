"""On-disk cache of renders: named numpy arrays under a content-hash key.

Entries are ``.npz`` files written atomically (temp file + ``os.replace``) holding the arrays
plus a sha256 checksum over every array's name, dtype, shape and bytes. An entry that cannot be
read or whose checksum does not match (truncated, corrupted, half-written by a crashed
process) is deleted and reported as a miss, never returned.

Folder: ``$ACTIVESTEREO_CACHE`` or ``~/.cache/activestereo``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from sim.formats import atomic_write_bytes

__all__ = ["ENV_CACHE", "RenderCache", "cache_key", "default_cache_dir", "resolve_cache"]

ENV_CACHE = "ACTIVESTEREO_CACHE"
_CHECKSUM = "__checksum__"


def default_cache_dir() -> Path:
    """``$ACTIVESTEREO_CACHE`` if set, else ``~/.cache/activestereo``."""
    env = os.environ.get(ENV_CACHE)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "activestereo"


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


def _checksum(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class RenderCache:
    """A folder of checksummed ``.npz`` entries.

    >>> cache = RenderCache("/tmp/c")            # doctest: +SKIP
    >>> cache.put(key, {"left": arr}); cache.get(key)["left"]   # doctest: +SKIP
    """

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()

    def path(self, key: str) -> Path:
        if not key or any(c not in "0123456789abcdef" for c in key):
            raise ValueError(f"cache key must be a lowercase hex digest, got {key!r}")
        return self.root / key[:2] / f"{key}.npz"

    def get(self, key: str) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or None (missing, unreadable or corrupt)."""
        path = self.path(key)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {name: z[name] for name in z.files}
            stored = str(arrays.pop(_CHECKSUM))
            if stored != _checksum(arrays):
                raise ValueError("checksum mismatch")
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            return None
        return arrays

    def put(self, key: str, arrays: Mapping[str, np.ndarray]) -> Path:
        """Store ``arrays`` under ``key`` atomically; returns the entry's path."""
        arrays = {str(k): np.asarray(v) for k, v in arrays.items()}
        if _CHECKSUM in arrays:
            raise ValueError(f"{_CHECKSUM!r} is a reserved array name")
        buf = io.BytesIO()
        np.savez(buf, **arrays, **{_CHECKSUM: np.array(_checksum(arrays))})
        return atomic_write_bytes(self.path(key), buf.getvalue())

    def __contains__(self, key: str) -> bool:
        return self.path(key).is_file()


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
