"""One word per quantity on every command, and the old spellings, kept for one release.

Every command names a quantity the same way (``--wt`` the temporal window, ``--window`` the
spatial one, ``--pattern`` the pattern family, ``--optics thin-lens|sharp``, ``--max-disp`` the
search bound, ``--clip-disp`` / ``--clip-depth`` a clip, ``--region`` the scored region,
``--out`` a folder and ``--pfm`` / ``--png`` / ``--json`` / ``--markdown`` / ``--ipynb`` /
``--py`` a file of that format, ``--print-json`` JSON on stdout). :data:`RENAMED` lists the
spellings of before 0.2.0; :func:`modernize` rewrites them in a command line before it is
parsed, and each one used prints one line saying what to pass instead (docs/cli.md lists them).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

__all__ = ["RENAMED", "READ_BY_THE_COMMAND", "Renamed", "modernize", "deprecated", "UNTIL"]

#: the release in which the old spellings stop working
UNTIL = "0.3.0"


@dataclass(frozen=True)
class Renamed:
    """An old option of ``commands`` ("render", "lab sweep temporal"): ``old`` (its
    spelling), ``new`` (what to pass instead, in words), ``takes_value`` (the old option takes
    a value), ``rewrite(value) -> tokens`` (the new tokens; None: ``new`` with the same value;
    a rewrite may return None for a value the old spelling shares with the new one, which then
    is no deprecation)."""

    commands: tuple[str, ...]
    old: str
    new: str
    takes_value: bool = True
    rewrite: Callable[[str | None], list[str] | None] | None = None

    def tokens(self, value: str | None) -> list[str] | None:
        if self.rewrite is not None:
            return self.rewrite(value)
        return [self.new] if value is None else [self.new, value]


def _range(value: str) -> list[str]:
    return ["--wt", f"1-{value}"]


def _match_window(value: str) -> list[str] | None:
    """``--window 5x3x3`` -> ``--window 5x3 --wt 3``; a 2-D window is today's spelling."""
    parts = value.lower().split("x")
    if len(parts) != 3:
        return None
    return ["--window", "x".join(parts[:2]), "--wt", parts[2]]


def _plot_out(value: str) -> list[str] | None:
    """``plot --out FILE.png`` -> ``--png FILE.png``; ``--out DIR`` (an analysis) stays."""
    return ["--png", value] if value.lower().endswith(".png") else None


def _export_out(value: str) -> list[str]:
    return ["--py" if value.lower().endswith(".py") else "--ipynb", value]


RENAMED: tuple[Renamed, ...] = (
    Renamed(("render", "pipeline"), "--patterns", "--pattern"),
    Renamed(("render", "reproduce", "pipeline", "subpixel"), "--sharp", "--optics sharp",
            takes_value=False, rewrite=lambda _: ["--optics", "sharp"]),
    Renamed(("patterns", "uniqueness"), "--single-shot", "the family single-shot instead of snb",
            takes_value=False, rewrite=lambda _: ["--single-shot"]),
    Renamed(("uniqueness",), "--json", "--print-json", takes_value=False),
    Renamed(("match",), "--out", "--pfm"),
    Renamed(("match",), "--frames", "--wt"),
    Renamed(("match",), "--window", "--window WxH --wt N", rewrite=_match_window),
    Renamed(("match",), "--max-depth", "--clip-depth"),
    Renamed(("match",), "--engine-cmd", "--engine 'cmd:COMMAND'",
            rewrite=lambda v: ["--engine", f"cmd:{v}"]),
    Renamed(("eval",), "--mask", "--region"),
    Renamed(("eval",), "--max-disp", "--clip-disp"),
    Renamed(("bench",), "--out", "--json"),
    Renamed(("plot",), "--out", "--png (a plot; --out DIR stays for --analysis)",
            rewrite=_plot_out),
    Renamed(("reproduce", "lab sweep temporal"), "--max-wt", "--wt 1-N", rewrite=_range),
    Renamed(("lab sweep window",), "--windows", "--window"),
    Renamed(("lab sweep window",), "--costs", "--cost"),
    Renamed(("lab export",), "--out", "--ipynb FILE or --py FILE", rewrite=_export_out),
)

#: old spellings a command reads itself, with the note of :func:`deprecated`:
#: (commands, old, new)
READ_BY_THE_COMMAND: tuple[tuple[tuple[str, ...], str, str], ...] = (
    (("render",), "--blur S", "--projector-psf S (with --optics thin-lens, --blur blurs on top "
                              "of the lens's PSF)"),
    (("match",), "--png without a file", "--png FILE"),
)

_notes: list[str] = []


def deprecated(command: str, old: str, new: str) -> None:
    """Say once on stderr that ``old`` (of ``command``) is deprecated and ``new`` replaces it."""
    text = (f"activestereo {command}: note: {old} is deprecated; pass {new} (the old spelling "
            f"works until {UNTIL})")
    if text not in _notes:
        _notes.append(text)
        print(text, file=sys.stderr)


def _command_of(argv: Sequence[str]) -> tuple[str, int]:
    """(the command path "lab sweep window", how many tokens it takes) of ``argv``."""
    words = []
    for token in argv[:3]:
        if token.startswith("-"):
            break
        words.append(token)
        if words[0] not in ("lab", "cache") or len(words) == 3 or (
                len(words) == 2 and words[1] != "sweep"):
            break
    return " ".join(words), len(words)


def modernize(argv: Sequence[str]) -> list[str]:
    """``argv`` with every old spelling of :data:`RENAMED` replaced by today's (a note on
    stderr for each); tokens after ``--`` are left alone."""
    argv = list(argv)
    _notes.clear()  # one note per old spelling and command line
    command, start = _command_of(argv)
    rules = [r for r in RENAMED if command in r.commands]
    if not rules:
        return argv
    out = argv[:start]
    i = start
    while i < len(argv):
        token = argv[i]
        if token == "--":
            out += argv[i:]
            break
        name, eq, inline = token.partition("=")
        rule = next((r for r in rules if r.old == name), None)
        if rule is None or not re.match(r"^--[a-z]", name):
            out.append(token)
            i += 1
            continue
        value = None
        if rule.takes_value:
            if eq:
                value = inline
            elif i + 1 < len(argv):
                value = argv[i + 1]
                i += 1
            else:  # no value: argparse says what is missing
                out.append(token)
                i += 1
                continue
        new = rule.tokens(value)
        if new is None:  # today's spelling too
            out += [name, value] if value is not None else [name]
        else:
            deprecated(command, rule.old, rule.new)
            out += new
        i += 1
    return out
