"""``activestereo cache info|clean``: where the render cache is, its size and cap; empty it."""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
from pathlib import Path

from sim.cache import (
    DEFAULT_MAX_GB,
    ENV_CACHE,
    ENV_CACHE_MAX_GB,
    RenderCache,
    format_size,
)

HELP = ("the render cache and numba's compiled kernels: 'info' (folders, sizes, cap) or 'clean' "
        "(remove entries)")
_KERNEL_FOLDER = re.compile(r"^[0-9a-f]{16}$")

_UNITS = {"b": 1, "kb": 1e3, "mb": 1e6, "gb": 1e9, "tb": 1e12, "k": 1e3, "m": 1e6, "g": 1e9,
          "t": 1e12, "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}
_SIZE = re.compile(r"\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([a-z]*)\s*")


def parse_size(text: str) -> float:
    """Bytes of a size such as "500MB", "4G", "1.5GiB" or "0" (decimal units unless "iB");
    an argparse type: its message says what to pass."""
    match = _SIZE.fullmatch(text.lower())
    if match is None or (match.group(2) and match.group(2) not in _UNITS):
        raise argparse.ArgumentTypeError(f"must be a size with a unit, e.g. 500MB, 4GB or "
                                         f"2GiB, got {text!r}")
    value, unit = float(match.group(1)), match.group(2)
    if not unit and value != 0:
        raise argparse.ArgumentTypeError(f"must be a size with a unit, e.g. {text}MB or "
                                         f"{text}GB, got {text!r}")
    size = value * _UNITS.get(unit, 1)
    if not math.isfinite(size):
        raise argparse.ArgumentTypeError(f"must be a finite size, e.g. 500MB or 4GB, got "
                                         f"{text!r}")
    return size


def days(text: str) -> float:
    """A number of days >= 0 (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number of days >= 0, got {text!r}")
    return value


def _entries(n: int) -> str:
    """"1 entry", "3 entries"."""
    return f"{n} entry" if n == 1 else f"{n} entries"


def add_arguments(parser) -> None:
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    actions.add_parser("info", help="the cache's folder, size, entry count and cap",
                       description="the cache's folder, size, entry count and cap")
    clean = actions.add_parser(
        "clean", help="remove every entry, or those unused for DAYS, or down to SIZE",
        description="remove every entry (no option), or only those unused for more than "
                    "--older-than DAYS, and/or the least recently used beyond --max-size")
    clean.add_argument("--older-than", type=days, default=None, metavar="DAYS",
                       help="remove the entries unused for more than DAYS days")
    clean.add_argument("--max-size", type=parse_size, default=None, metavar="SIZE",
                       help="remove the least recently used entries until the cache is at "
                            "most SIZE (e.g. 500MB, 2GB)")


def _folder_bytes(folder: Path) -> int:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())


def _kernel_folders() -> tuple[Path, list[Path]]:
    """(the folder of this code's compiled kernels, the folders of other versions' kernels:
    stale, never read again) under ``~/.cache/activestereo/numba``."""
    from stereo.numba_policy import numba_cache_dir

    current = numba_cache_dir()
    root = current.parent
    stale = sorted(p for p in root.iterdir() if p.is_dir() and p != current
                   and _KERNEL_FOLDER.match(p.name)) if root.is_dir() else []
    return current, stale


def _kernel_info() -> None:
    current, stale = _kernel_folders()
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen and Path(chosen) != current:
        print(f"compiled kernels: {chosen} ($NUMBA_CACHE_DIR, yours to manage)")
        return
    size = format_size(_folder_bytes(current)) if current.is_dir() else "not created yet"
    print(f"compiled kernels (numba): {current} ({size})")
    if stale:
        print(f"  {len(stale)} folders of other code versions "
              f"({format_size(sum(_folder_bytes(p) for p in stale))}): never read; "
              "`activestereo cache clean` removes them")


def _info(cache: RenderCache) -> None:
    usage = cache.usage()
    where = (f"${ENV_CACHE}" if os.environ.get(ENV_CACHE)
             else f"the default; ${ENV_CACHE} moves it")
    exists = "" if cache.root.is_dir() else ", not created yet"
    print(f"folder: {cache.root} ({where}{exists})")
    print(f"size: {format_size(usage.total_bytes)} in "
          f"{_entries(usage.entries + usage.other_entries)}")
    if usage.other_entries:
        print(f"  of which {usage.other_entries} of an older format "
              f"({format_size(usage.other_bytes)}): never read; `activestereo cache clean` "
              "removes them")
    if usage.temporaries:
        print(f"temporary files: {usage.temporaries} ({format_size(usage.temporary_bytes)}), "
              "writes in progress or left by killed processes")
    source = (f"${ENV_CACHE_MAX_GB}" if os.environ.get(ENV_CACHE_MAX_GB, "").strip()
              else f"the default; ${ENV_CACHE_MAX_GB} sets it in GB")
    print(f"cap: {format_size(usage.max_bytes)} ({source}); the least recently used entries "
          "are removed beyond it")
    _kernel_info()


def run(args) -> int:
    if args.action == "info":
        _info(RenderCache())
        return 0
    older_than_s = None if args.older_than is None else args.older_than * 86400.0
    try:
        cache = RenderCache()
    except ValueError:  # a bad $ACTIVESTEREO_CACHE_MAX_GB does not stop a clean
        cache = RenderCache(max_bytes=DEFAULT_MAX_GB * 1e9)
    removed = cache.clean(older_than_s=older_than_s, max_bytes=args.max_size)
    entries = [f for f in removed if f.kind != "temporary"]
    temporaries = len(removed) - len(entries)
    left = cache.usage()
    extra = f" and {temporaries} left-over temporary files" if temporaries else ""
    print(f"removed {_entries(len(entries))} ({format_size(sum(f.size for f in entries))})"
          f"{extra} from {cache.root}; left: {_entries(left.entries + left.other_entries)} "
          f"({format_size(left.total_bytes)})")
    if args.older_than is None and args.max_size is None:  # a full clean: stale kernels too
        _, stale = _kernel_folders()
        if stale:
            size = sum(_folder_bytes(p) for p in stale)
            for folder in stale:
                shutil.rmtree(folder, ignore_errors=True)
            print(f"removed the compiled kernels of {len(stale)} other code versions "
                  f"({format_size(size)})")
    return 0
