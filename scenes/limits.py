"""The memory one operation may allocate, and the one-line refusal when it would need more.

Every stage uses it (scene textures and meshes, patterns, renders, the sensor, the
experiments); it lives in :mod:`scenes`, the first stage, so that no stage imports a later one.

Allocations sized by a user's numbers (image sizes, plane counts, stripes, windows, samples per
pixel) are estimated before they are made and refused with :func:`check_memory`: "a pattern of
6 x 768 x 1000000 float32 needs 17.17 GiB, more than the 2.00 GiB allowed; pass ...".

The limit is 2 GiB, or the environment variable ``ACTIVESTEREO_MEMORY_LIMIT_GB`` (GiB, a number
> 0, e.g. ``8`` or ``0.5``; ``inf`` for no limit of its own), and never more than the memory the
OS reports as available (``MemAvailable`` in ``/proc/meminfo``), read at each check.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable

__all__ = ["DEFAULT_MEMORY_LIMIT", "MEMORY_LIMIT_ENV", "check_memory", "check_available_memory",
           "format_gib", "memory_limit", "positive_env_number"]

#: Bytes one operation may allocate when ``ACTIVESTEREO_MEMORY_LIMIT_GB`` is not set.
DEFAULT_MEMORY_LIMIT = 2 * 1024**3
#: The environment variable that sets the limit, in GiB.
MEMORY_LIMIT_ENV = "ACTIVESTEREO_MEMORY_LIMIT_GB"


def positive_env_number(name: str, refusal: Callable[[str], str]) -> float | None:
    """The number > 0 (inf allowed) that environment variable ``name`` holds, or None when it
    is unset or blank; ValueError with ``refusal(text)`` for anything else."""
    text = os.environ.get(name, "").strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value > 0:
        raise ValueError(refusal(text))
    return value


def _configured_limit() -> float:
    """Bytes allowed by ``ACTIVESTEREO_MEMORY_LIMIT_GB`` (or the default); may be inf."""
    gib = positive_env_number(
        MEMORY_LIMIT_ENV, lambda text: f"{MEMORY_LIMIT_ENV} must be a number of GiB > 0 (e.g. "
                                       f"8), got {text[:40]!r}; set it so or unset it for the "
                                       "default 2 GiB")
    return float(DEFAULT_MEMORY_LIMIT) if gib is None else gib * 2**30


def _available_memory() -> float:
    """Bytes the OS says are available (``MemAvailable``), or inf where it does not say."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    return math.inf


def check_available_memory(nbytes: float, what: str, remedy: str) -> None:
    """Refuse (ValueError, one line) a whole command whose estimated peak ``nbytes`` exceeds
    the memory the OS says is available (each of its allocations is also held to
    :func:`memory_limit`); a one-line note on stderr with the estimate when it exceeds the
    configured limit of one operation."""
    available = _available_memory()
    if nbytes > available:
        raise ValueError(f"{what} needs about {format_gib(nbytes)} at its peak, more than the "
                         f"{format_gib(available)} of memory available; {remedy}")
    configured = _configured_limit()
    if nbytes > configured:  # it fits, but a user should know before it starts
        print(f"note: {what} needs about {format_gib(nbytes)} at its peak (more than the "
              f"{format_gib(configured)} one operation may take; "
              f"{format_gib(available)} available)", file=sys.stderr)


def memory_limit() -> float:
    """Bytes one operation may allocate: the configured limit, at most the available memory."""
    return min(_configured_limit(), _available_memory())


def format_gib(nbytes: float) -> str:
    """``nbytes`` for a message: "8.58 GiB" (3 significant digits above 100000 GiB, MiB below
    1 GiB: "9.00 MiB")."""
    gib = nbytes / 2**30
    if gib < 1:
        return f"{nbytes / 2**20:.2f} MiB"
    return f"{gib:.3g} GiB" if gib >= 1e5 else f"{gib:.2f} GiB"


def check_memory(nbytes: float, what: str, remedy: str) -> None:
    """Refuse (ValueError, one line) when ``what`` would need more than :func:`memory_limit`.

    ``what`` names the allocation ("a pattern of 6 x 768 x 1000000 float32"); ``remedy`` says
    what to pass instead ("pass a smaller --width"). The message reads "WHAT needs X GiB, more
    than the Y GiB allowed; REMEDY (or raise ACTIVESTEREO_MEMORY_LIMIT_GB)", and names the
    available memory instead when that is the bound.
    """
    configured = _configured_limit()
    available = _available_memory()
    limit = min(configured, available)
    if nbytes <= limit:
        return
    need, have = format_gib(nbytes), format_gib(limit)
    if need == have:  # just above the limit: show the bytes
        need, have = f"{int(nbytes)} bytes", f"{int(limit)} bytes"
    if available < configured:
        bound = f"the {have} of memory available; {remedy}"
    else:
        bound = f"the {have} allowed; {remedy} (or raise {MEMORY_LIMIT_ENV})"
    raise ValueError(f"{what} needs {need}, more than {bound}")
