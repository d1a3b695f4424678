"""Atomic writes and strict JSON: every writer of :mod:`sim.io` writes a temporary file in the
target folder and renames it into place, so a reader never sees a half-written file and an
interrupted run leaves nothing behind."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import socket
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

__all__ = ["HOST", "process_running", "atomic_write_bytes", "atomic_write_text", "json_text",
           "write_json", "link_identical_files"]


_UMASK = os.umask(0)
os.umask(_UMASK)


#: this host's name as it goes into the names of temporaries (letters, digits and '-' only)
HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"


def process_running(pid: int) -> bool:
    """Whether process ``pid`` of this host exists and is not a zombie (the writer of a
    temporary named after it may still finish it)."""
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process, or a pid beyond this system's range
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    return True


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *,
                       tmp_name: str | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, then
    rename). ``tmp_name``: the temporary's file name (created exclusively; e.g. one naming this
    host and process, so that a sweeper can tell a killed writer's), else a random one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if tmp_name is None:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
    else:
        tmp = path.parent / tmp_name
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:  # gone already, or the disk refuses: the first error is the one
            pass
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def _finite_or_none(obj):
    """``obj`` with every NaN / +-inf float (numpy values and arrays included) replaced by
    None; other values as they are."""
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    elif isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def json_text(obj, *, indent: int = 2, strict: bool = True) -> str:
    """``obj`` as JSON text (sorted keys, numpy values converted), without a final newline.

    Strict JSON (RFC 8259, what every parser reads): a NaN or infinite float becomes ``null``.
    ``strict=False`` writes Python's ``NaN`` / ``Infinity`` tokens instead, which Python's json
    module reads back as floats (for files only this package reads).
    """
    def dump(value, allow_nan):
        return json.dumps(value, indent=indent, sort_keys=True, default=_json_default,
                          allow_nan=allow_nan)

    try:
        return dump(obj, allow_nan=not strict)
    except ValueError as exc:  # a non-finite float: the same text with null in its place
        if not strict or "Circular" in str(exc):
            raise
        return dump(_finite_or_none(obj), allow_nan=False)


def write_json(path: str | os.PathLike, obj, *, indent: int = 2, strict: bool = True) -> Path:
    """Write :func:`json_text` of ``obj`` atomically: strict JSON, NaN and +-inf as ``null``
    (``strict=False``: Python's ``NaN`` / ``Infinity`` tokens)."""
    return atomic_write_text(path, json_text(obj, indent=indent, strict=strict) + "\n")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def link_identical_files(roots: Iterable[str | os.PathLike]) -> tuple[int, int]:
    """Make files under ``roots`` with the same bytes one file on disk (hard links), as conda
    and pip caches do; returns (files linked, bytes saved).

    Each duplicate is replaced atomically (a link under a temporary name, then a rename), so a
    reader sees the same bytes throughout. Every writer of this package replaces a file rather
    than writing into it, so a later rewrite of one name leaves the others as they were. Where
    the file system has no hard links (or across devices) the copies stay as they are.
    """
    by_size: dict[int, list[Path]] = {}
    for root in roots:
        root = Path(root)
        if root.is_dir():
            for path in sorted(root.rglob("*")):
                if path.is_file() and not path.is_symlink() and not path.name.startswith("."):
                    by_size.setdefault(path.stat().st_size, []).append(path)
    linked = saved = 0
    for size, paths in by_size.items():
        if size == 0 or len(paths) < 2:
            continue
        first_of: dict[str, tuple[Path, tuple[int, int]]] = {}
        digest_of: dict[tuple[int, int], str] = {}  # a file linked already is not read again
        for path in paths:
            st = path.stat()
            inode = (st.st_dev, st.st_ino)
            if inode not in digest_of:
                digest_of[inode] = _sha256(path)
            first, first_inode = first_of.setdefault(digest_of[inode], (path, inode))
            if first_inode == inode:
                continue
            tmp = path.parent / f".{path.name}.{os.getpid()}.link.tmp"
            try:
                os.link(first, tmp)
                os.replace(tmp, path)
            except OSError:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                continue
            linked += 1
            if st.st_nlink == 1:  # its last name: its blocks are free now
                saved += size
    return linked, saved
