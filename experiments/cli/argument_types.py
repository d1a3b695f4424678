"""Argument types shared by the subcommands: argparse ``type=`` functions that refuse what an
option cannot mean (NaN, inf, negatives, zero) while the command line is parsed.

Each type's message starts with "must", so the parser (:class:`experiments.cli.CommandParser`)
prints it as ``--option must be ..., got VALUE``. Use them as ``type=integer(minimum=1)`` or
with the ready-made ones below.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["integer", "number", "number_list", "integer_list", "range_text", "non_negative_int",
           "positive_int", "positive_number", "non_negative_number", "finite_number", "seed",
           "from_parser", "file_stem"]


def _text(value) -> str:
    """12 -> "12", 0.5 -> "0.5", 1e-9 -> "1e-09"."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def _bounds_text(kind: str, minimum, maximum, exclusive: bool) -> str:
    """"an integer >= 0", "a finite number > 0", "an integer 1..16", ..."""
    if minimum is not None and maximum is not None:
        return (f"{kind} > {_text(minimum)} and <= {_text(maximum)}" if exclusive
                else f"{kind} {_text(minimum)}..{_text(maximum)}")
    if minimum is not None:
        return f"{kind} {'>' if exclusive else '>='} {_text(minimum)}"
    if maximum is not None:
        return f"{kind} <= {_text(maximum)}"
    return kind


def integer(minimum: int | None = None, maximum: int | None = None, *,
            unit: str = "") -> Callable[[str], int]:
    """An argparse type: a whole number within [minimum, maximum] (either may be None)."""
    wanted = _bounds_text("an integer", minimum, maximum, exclusive=False) + (
        f" {unit}" if unit else "")

    def parse(text: str) -> int:
        try:
            value = int(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}") from None
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def number(minimum: float | None = None, maximum: float | None = None, *,
           exclusive_minimum: bool = False, allow_inf: bool = False,
           unit: str = "", hint: str = "") -> Callable[[str], float]:
    """An argparse type: a float within the bounds (``exclusive_minimum``: > minimum); NaN is
    always refused, +-inf unless ``allow_inf`` (then only inf above the minimum). ``hint`` is
    added to the message (e.g. "or inf for no clip")."""
    kind = "a number" if allow_inf else "a finite number"
    wanted = _bounds_text(kind, minimum, maximum, exclusive_minimum) + (
        f" {unit}" if unit else "") + (f" {hint}" if hint else "")

    def parse(text: str) -> float:
        try:
            value = float(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}") from None
        low = minimum is not None and (value <= minimum if exclusive_minimum
                                       else value < minimum)
        high = maximum is not None and value > maximum
        if math.isnan(value) or (math.isinf(value) and not allow_inf) or low or high:
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text.strip()}")
        return value

    parse.__name__ = "number"
    return parse


def number_list(count: int | None = None, *, minimum: float | None = None,
                example: str = "0.5,1,2", unit: str = "",
                maximum: float | None = None) -> Callable[[str], tuple[float, ...]]:
    """An argparse type: comma-separated finite numbers (``count`` of them if given, each
    >= ``minimum`` and <= ``maximum`` if given), e.g. ``"0.5,1,2,4"`` -> (0.5, 1.0, 2.0,
    4.0)."""
    how_many = f"{count} " if count else ""
    bound = f" >= {minimum:g}" if minimum is not None else ""
    bound += f" and <= {maximum:g}" if maximum is not None else ""
    wanted = (f"{how_many}comma-separated finite numbers{bound}{f' ({unit})' if unit else ''} "
              f"like {example}")

    def parse(text: str) -> tuple[float, ...]:
        try:  # an empty item ("1,,2", "1,") is a typo, not a number left out
            values = tuple(float(part) for part in text.split(","))
        except ValueError:
            values = ()
        if (not values or (count is not None and len(values) != count)
                or not all(math.isfinite(v) for v in values)
                or (minimum is not None and min(values) < minimum)
                or (maximum is not None and max(values) > maximum)):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}")
        return values

    parse.__name__ = "number_list"
    return parse


def integer_list(minimum: int = 1, *, example: str = "1-7", unit: str = "",
                 odd: bool = False) -> Callable[[str], tuple[int, ...]]:
    """An argparse type: integers >= ``minimum`` (odd ones with ``odd``) as a comma list and
    ranges, ``"1-7"``, ``"1,3,5"``, ``"1-4,6"`` -> sorted, without repeats."""
    kind = "odd integers" if odd else "integers"
    wanted = (f"{kind} >= {minimum}{f' ({unit})' if unit else ''} as a list or range like "
              f"{example}")

    def parse(text: str) -> tuple[int, ...]:
        values: set[int] = set()
        try:
            for part in (p.strip() for p in text.split(",")):
                if not part:
                    continue
                low, dash, high = part.partition("-")
                lo, hi = int(low), int(high) if dash else int(low)
                if hi < lo or hi - lo > 100_000:
                    raise ValueError
                values.update(range(lo, hi + 1, 2 if odd and dash else 1))
        except ValueError:
            values = set()
        if not values or min(values) < minimum or (odd and any(v % 2 == 0 for v in values)):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}")
        return tuple(sorted(values))

    parse.__name__ = "integer_list"
    return parse


def range_text(values) -> str:
    """(1, 2, 3, 5) -> "1-3,5": the shortest list or range of :func:`integer_list`."""
    values, parts, i = sorted(values), [], 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1] == values[j] + 1:
            j += 1
        parts.append(str(values[i]) if j == i else f"{values[i]}-{values[j]}")
        i = j + 1
    return ",".join(parts)


def from_parser(parse: Callable[[str], object]) -> Callable[[str], object]:
    """An argparse type from a parser that raises ValueError with a full message."""
    def wrapped(text: str):
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    wrapped.__name__ = parse.__name__
    return wrapped


def file_stem(text: str) -> str:
    """A file name without folders (letters, digits, '-', '_', '.'; not '.' or '..'): names
    of files written into --out stay inside it."""
    import re

    if not re.fullmatch(r"[A-Za-z0-9_.-]+", text or "") or set(text) == {"."}:
        raise argparse.ArgumentTypeError(f"must be a file name without folders (letters, "
                                         f"digits, '-', '_', '.'), got {text!r}")
    return text


non_negative_int = integer(minimum=0)
positive_int = integer(minimum=1)
positive_number = number(minimum=0, exclusive_minimum=True)
non_negative_number = number(minimum=0)
finite_number = number()
#: numpy seeds: any integer >= 0
seed = integer(minimum=0)
