"""One vocabulary across the commands: each option name has one meaning on every command, the
old spellings print one note and still work, and docs/cli.md is what the parsers say."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from experiments.cli import build_parser, main
from experiments.cli.reference import DOC, _subparsers, cli_markdown
from experiments.cli.vocabulary import RENAMED, modernize
from sim.io import read_pfm


def _options() -> dict[str, list[tuple[str, argparse.Action]]]:
    """option string -> [(command path, its action)] over every command of the parser."""
    seen: dict[str, list] = {}

    def walk(path, parser):
        for a in parser._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if a.help == argparse.SUPPRESS:  # a hidden old spelling
                continue
            for o in a.option_strings:
                seen.setdefault(o, []).append((path, a))
        for name, sub in _subparsers(parser):
            walk(f"{path} {name}", sub)

    for name, sub in _subparsers(build_parser()):
        walk(name, sub)
    return seen


def test_docs_cli_md_is_current():
    assert DOC.read_text(encoding="utf-8") == cli_markdown(), (
        "docs/cli.md is not current: run python -m experiments.cli.reference")


def test_each_option_name_means_one_thing():
    options = _options()
    # --out is always a folder; an option named after a format is a file of that format
    assert {a.metavar for _, a in options["--out"]} == {"DIR"}, options["--out"]
    for fmt in ("--pfm", "--png", "--ply", "--json", "--markdown", "--ipynb", "--py"):
        for path, a in options.get(fmt, []):
            assert a.metavar == "FILE" or a.metavar is None and fmt == "--ply", (fmt, path)
    # a temporal window is frames: one number, or a list where a command sweeps it
    for path, a in options["--wt"]:
        assert a.metavar in (None, "N", "LIST"), (path, a.metavar)
        assert ("frame" in a.help), (path, a.help)
    # the optics: one spelling, the same choices everywhere
    assert {tuple(a.choices) for _, a in options["--optics"]} == {("thin-lens", "sharp")}
    # --max-disp is the search bound everywhere, never a clip; --max-depth never metres
    for path, a in options["--max-disp"]:
        assert "clip" not in a.help and "searched" in a.help, (path, a.help)
    for path, a in options.get("--max-depth", []):
        assert "segments" in a.help, (path, a.help)
    # the old names of a quantity are gone from every help
    for old in ("--patterns", "--max-wt", "--sharp", "--mask", "--windows", "--costs",
                "--engine-cmd", "--blur"):
        assert old not in options, old


@pytest.mark.parametrize("old, new", [
    ("render wall --patterns snb --out d", "render wall --pattern snb --out d"),
    ("render wall --pattern snb --sharp --out d",
     "render wall --pattern snb --optics sharp --out d"),
    ("match ds --engine st --window 5x3x3 --out d.pfm",
     "match ds --engine st --window 5x3 --wt 3 --pfm d.pfm"),
    ("match ds --engine bm --window 5x5 --out d.pfm",
     "match ds --engine bm --window 5x5 --pfm d.pfm"),
    ("match ds --engine-cmd ./x --frames 2 --out=d.pfm --max-depth 3",
     "match ds --engine cmd:./x --wt 2 --pfm d.pfm --clip-depth 3"),
    ("eval ds e.pfm --mask nonocc --max-disp 60", "eval ds e.pfm --region nonocc --clip-disp 60"),
    ("reproduce --max-wt 9", "reproduce --wt 1-9"),
    ("lab sweep temporal ds --max-wt 4 --out o", "lab sweep temporal ds --wt 1-4 --out o"),
    ("lab sweep window ds --windows 3,5 --costs sad --out o",
     "lab sweep window ds --window 3,5 --cost sad --out o"),
    ("lab export 1 --out x.py", "lab export 1 --py x.py"),
    ("bench small --out r.json", "bench small --json r.json"),
    ("plot d --out p.png", "plot d --png p.png"),
    ("plot d --analysis claims --out a", "plot d --analysis claims --out a"),
    ("uniqueness gray --json", "uniqueness gray --print-json"),
    ("match ds --engine bm --pfm d.pfm -- --out", "match ds --engine bm --pfm d.pfm -- --out"),
])
def test_old_spellings_are_rewritten_with_one_note(old, new, capsys):
    assert modernize(old.split()) == new.split()
    notes = capsys.readouterr().err.splitlines()
    if old == new:
        assert notes == []
    else:
        assert notes and all(" note: " in n and "is deprecated; pass " in n for n in notes)
        assert len(notes) == len(set(notes))


def test_every_renamed_option_is_an_option_of_its_commands_no_more():
    """The old spellings are not options of the parser (a note rewrites them), except the hidden
    ones a command still reads itself (--single-shot, --blur)."""
    options = _options()
    for rule in RENAMED:
        if rule.old in ("--out", "--window", "--json"):  # today's names with other values
            continue
        assert rule.old not in options or all(p not in rule.commands
                                               for p, _ in options[rule.old]), rule


def test_an_old_spelling_gives_the_bytes_of_the_new(tmp_path, capsys):
    ds = tmp_path / "ds"
    assert main(["render", "table", "--pattern", "snb", "--scale", "0.2", "--out", str(ds),
                 "--quiet"]) == 0
    old, new = tmp_path / "old.pfm", tmp_path / "new.pfm"
    capsys.readouterr()
    assert main(["match", str(ds), "--engine", "spacetime", "--window", "5x3x3", "--out",
                 str(old), "--png"]) == 0
    err = capsys.readouterr().err
    assert "--out is deprecated; pass --pfm" in err and "--png without a file" in err
    assert main(["match", str(ds), "--engine", "spacetime", "--window", "5x3", "--wt", "3",
                 "--pfm", str(new)]) == 0
    assert "deprecated" not in capsys.readouterr().err
    np.testing.assert_array_equal(read_pfm(old), read_pfm(new))
    assert old.read_bytes() == new.read_bytes() and old.with_suffix(".png").is_file()
