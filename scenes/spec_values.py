"""The checks of a scene file's values: each mistake is one SceneFileError line naming the file,
the key path and what was expected."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["SceneFileError"]


class SceneFileError(ValueError):
    """A scene file (or built-in spec) is invalid; the message is one line."""


def _repr_pieces(value, path: set, depth: int):
    """``repr(value)`` piece by piece, lazily: the caller stops when it has enough, so a huge
    or recursive value (a YAML alias bomb) costs only the pieces read. Strings and bytes are
    cut to their first 200 characters; containers below depth 20 show as ``[...]``."""
    kind = type(value)
    if kind in (str, bytes):
        yield repr(value if len(value) <= 200 else value[:200])
        return
    if kind not in (list, tuple, dict):
        yield repr(value)
        return
    opening, closing = {list: "[]", tuple: "()", dict: "{}"}[kind]
    if id(value) in path or depth >= 20:
        yield opening + "..." + closing
        return
    path.add(id(value))
    yield opening
    items = value.items() if kind is dict else ((None, v) for v in value)
    for i, (key, item) in enumerate(items):
        if i:
            yield ", "
        if kind is dict:
            yield from _repr_pieces(key, path, depth + 1)
            yield ": "
        yield from _repr_pieces(item, path, depth + 1)
    if kind is tuple and len(value) == 1:
        yield ","
    yield closing
    path.discard(id(value))


def file_kind(value) -> str:
    """What a whole file parsed to, for a message that must not quote the file (it may be any
    file a user points at): "plain text of 1123 characters", "a list of 3 items", "a number"."""
    if isinstance(value, str):
        return f"plain text of {len(value)} characters, not YAML keys and values"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} items"
    if isinstance(value, bool):
        return "a true / false value"
    if isinstance(value, (int, float)):
        return "a number"
    return f"a YAML {type(value).__name__}"


def short_repr(value, limit: int = 60) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters; reads only the first pieces of
    a large value's repr (never the whole of it)."""
    text, raw = "", []
    for piece in _repr_pieces(value, set(), 0):
        raw.append(piece)
        text = " ".join("".join(raw).split())
        if len(text) > limit:
            break
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dataclass(frozen=True)
class SpecContext:
    source: str
    base_dir: Path

    def fail(self, path: str, expected: str):
        where = f"{self.source}: {path}" if path else self.source
        raise SceneFileError(" ".join(f"{where}: {expected}".split()))


def spec_mapping(ctx: SpecContext, value, path: str, allowed, required=()) -> dict:
    if value is None and not path:
        ctx.fail(path, "the file is empty; expected a mapping with an 'objects' list")
    if not isinstance(value, dict):  # a whole file's contents are not quoted
        ctx.fail(path, f"expected a mapping with keys {', '.join(allowed)}, "
                       f"got {short_repr(value) if path else file_kind(value)}")
    for key in value:
        if not isinstance(key, str) or key not in allowed:
            ctx.fail(f"{path}.{key}" if path else str(key),
                     f"unknown key; expected one of: {', '.join(allowed)}")
    for key in required:
        if key not in value:
            ctx.fail(f"{path}.{key}" if path else key, f"missing; expected key {key!r}")
    return value


def spec_number(ctx: SpecContext, value, path: str, *, lo=None, hi=None, positive=False,
            unit: str = "") -> float:
    what = "a positive number" if positive else "a number"
    if lo is not None and hi is not None:
        what = f"a number in [{lo:g}, {hi:g}]"
    what += f" ({unit})" if unit else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = (" (a string: YAML reads 1e-3 and 1.0e9 as text; write 1.0e-3 or 1.0e+9, "
                        "a dot and a signed exponent)")
            except ValueError:
                pass
        ctx.fail(path, f"expected {what}, got {short_repr(value)}{hint}")
    v = float(value)
    if (not math.isfinite(v) or (positive and v <= 0) or (lo is not None and v < lo)
            or (hi is not None and v > hi)):
        ctx.fail(path, f"expected {what}, got {short_repr(value)}")
    return v


def spec_integer(ctx: SpecContext, value, path: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        ctx.fail(path, f"expected an integer in {lo}..{hi}, got {short_repr(value)}")
    return int(value)


def spec_vector(ctx: SpecContext, value, path: str, n: int, *, positive=False,
                unit: str = "") -> np.ndarray:
    kind = "positive numbers" if positive else "numbers"
    if not isinstance(value, (list, tuple)) or len(value) != n:
        ctx.fail(path, f"expected a list of {n} {kind}{f' ({unit})' if unit else ''}, "
                       f"got {short_repr(value)}")
    return np.array([spec_number(ctx, v, f"{path}[{i}]", positive=positive, unit=unit)
                     for i, v in enumerate(value)])


def spec_string(ctx: SpecContext, value, path: str) -> str:
    if not isinstance(value, str) or not value.strip():
        ctx.fail(path, f"expected a non-empty string, got {short_repr(value)}")
    return value
