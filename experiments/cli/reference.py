"""docs/cli.md, generated from the argument parsers: every command, its arguments and options
with their help, and the old spellings that still work. ``python -m experiments.cli.reference``
writes it (``--check``: exit 1 when the file is not current); a test keeps it current."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["cli_markdown", "DOC"]

#: the generated file, in a checkout
DOC = Path(__file__).resolve().parents[2] / "docs" / "cli.md"


def _help(action: argparse.Action) -> str:
    text = action.help or ""
    if "%(" in text:
        text = text % {**vars(action), "prog": "activestereo"}
    return " ".join(text.replace("%%", "%").split())


def _flags(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"`{action.metavar or action.dest}`" + (" ..." if action.nargs in ("*", "+")
                                                      else "")
    takes = action.nargs != 0
    meta = action.metavar or (("{" + ",".join(map(str, action.choices)) + "}")
                              if action.choices else action.dest.upper())
    value = f" {meta}" if takes else ""
    if action.nargs == "?" and takes:
        value = f" [{meta}]"
    return ", ".join(f"`{o}{value}`" for o in action.option_strings)


def _actions(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
            and a.help != argparse.SUPPRESS]


def _subparsers(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return list(a.choices.items())
    return []


def _section(path: str, parser: argparse.ArgumentParser, level: int) -> list[str]:
    lines = [f"{'#' * level} `activestereo {path}`", ""]
    description = " ".join((parser.description or "").split())
    if description:
        lines += [description, ""]
    actions = _actions(parser)
    if actions:
        lines += ["| argument | what it is |", "|---|---|"]
        for a in actions:
            text = _help(a).replace("|", "\\|")
            if a.choices and a.option_strings and a.metavar:
                text += f" (one of: {', '.join(map(str, a.choices))})"
            lines.append(f"| {_flags(a)} | {text} |")
        lines.append("")
    for name, sub in _subparsers(parser):
        lines += _section(f"{path} {name}", sub, min(level + 1, 4))
    return lines


def cli_markdown() -> str:
    """The text of docs/cli.md."""
    from experiments.cli.main import build_parser
    from experiments.cli.vocabulary import READ_BY_THE_COMMAND, RENAMED, UNTIL

    parser = build_parser()
    lines = ["# The command line", "",
             "Generated from the argument parsers (`python -m experiments.cli.reference` writes "
             "this file; a test checks that it is current). Every command reports a problem in "
             "one line, `activestereo CMD: error: ...`, and exits with 2 for bad input, 1 for "
             "the environment (permissions, a full disk, memory), 3 for a sweep that ran with "
             "failed points, 130 after Ctrl-C.", "",
             "One word per quantity on every command: `--wt` the temporal window (frames), "
             "`--window` the spatial one (px), `--pattern` the pattern family, `--optics "
             "thin-lens|sharp`, `--max-disp` the disparity search bound, `--clip-disp` / "
             "`--clip-depth` a clip, `--region` the scored pixels, `--frames` frames rendered, "
             "`--out` a folder, and `--pfm` / `--png` / `--json` / `--markdown` / `--ipynb` / "
             "`--py` a file of that format; `--print-json` prints JSON. A command that sweeps "
             "a quantity takes a list or range of it (`--wt 1-7`, `--window 3,5,9`).", ""]
    for name, sub in _subparsers(parser):
        lines += _section(name, sub, 2)
    lines += ["## Old spellings", "",
              f"Kept until {UNTIL}: each prints one line saying what to pass instead, then works "
              "as before.", "", "| command | old | pass instead |", "|---|---|---|"]
    for r in RENAMED:
        for command in r.commands:
            lines.append(f"| `{command}` | `{r.old}` | {r.new} |")
    for commands, old, new in READ_BY_THE_COMMAND:
        for command in commands:
            lines.append(f"| `{command}` | `{old}` | {new} |")
    from experiments.harness.parameters import DEPRECATED_PARAMETERS

    for old, new in DEPRECATED_PARAMETERS.items():
        lines.append(f"| point files (`sweep`, `bench`) | `{old}:` | {new} |")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Write docs/cli.md (or, with ``--check``, exit 1 when it is not current)."""
    args = list(sys.argv[1:] if argv is None else argv)
    text = cli_markdown()
    if "--check" in args:
        current = DOC.read_text(encoding="utf-8") if DOC.exists() else ""
        if current != text:
            print(f"{DOC} is not current; run python -m experiments.cli.reference",
                  file=sys.stderr)
            return 1
        return 0
    from sim.io import atomic_write_text

    atomic_write_text(DOC, text)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
