"""Every option that takes a value, of every subcommand, given each of a list of bad values
(NaN, inf, 1e400, negatives, huge numbers, empty and malformed text), in process: the command
never ends in a traceback, exits 0, 1, 2 or 3, says a refusal in one line (deprecation notes and
progress lines aside), and ends within seconds. Each subcommand starts from a command line that
is valid, or that fails fast at its own check, so that an accepted value costs little; the
option under test replaces the same option there. (Found: `pipeline --scale 1e9` ended in
numpy's "array is too big"; the rig now refuses the scale.)"""

from __future__ import annotations

import argparse
import contextlib
import io
import signal

import pytest

from experiments.cli.main import build_parser, main

BAD_VALUES = ("nan", "inf", "-1", "0", "1e400", "1e9", "-1e9", "", "abc", "1,,2")
SECONDS = 20  # per case; accepted values run the command at 160 x 120

BASES = {
    "render": ["render", "wall", "--pattern", "snb", "--scale", "0.25", "--out", "{out}/r",
               "--quiet"],
    "patterns": ["patterns", "snb", "--out", "{out}/p"],
    "uniqueness": ["uniqueness", "snb"],
    "match": ["match", "{ds}", "--engine", "bm", "--pfm", "{out}/d.pfm"],
    "eval": ["eval", "{ds}", "{out}/none.pfm"],
    "subpixel": ["subpixel", "{ds}", "{out}/none.pfm"],
    "decode": ["decode", "{ds}", "--out", "{out}/dec"],
    "compare": ["compare", "{out}/none.json", "{out}/none.json"],
    "plot": ["plot", "{out}/none", "--png", "{out}/p.png"],
    "cache": ["cache", "info"],
    "presets": ["presets"],
    "bench": ["bench", "{out}/none.yaml", "--json", "{out}/b.json"],
    "sweep": ["sweep", "{out}/none.yaml", "--out", "{out}/s", "--dry-run"],
    "lab": ["lab", "export", "1", "--out", "{out}/l.py"],
    "reproduce": ["reproduce", "--scale", "0.25", "--out", "{out}/r", "--patterns", "nope"],
    "pipeline": ["pipeline", "--scale", "0.1", "--out", "{out}/p"],
}


class _TooLong(BaseException):
    pass


def _options(command: str) -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [a.option_strings[-1] for a in sub.choices[command]._actions
            if a.option_strings and a.nargs != 0 and a.dest != "help"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A small rendered dataset (the Gray code with inverses, decodable) to match, score and
    decode."""
    ds = tmp_path_factory.mktemp("fuzz") / "ds"
    assert main(["render", "wall", "--pattern", "gray-complementary", "--scale", "0.25",
                 "--out", str(ds), "--quiet"]) == 0
    return ds


def test_every_subcommand_is_covered():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) <= set(BASES)


@pytest.mark.parametrize("command", list(BASES))
def test_bad_values_of_every_option(command, dataset, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

    def too_long(*_):
        raise _TooLong

    old = signal.signal(signal.SIGALRM, too_long)
    problems, cases = [], 0
    try:
        for flag in _options(command):
            for value in BAD_VALUES:
                cases += 1  # a fresh folder each: an earlier case's outputs change nothing
                out = tmp_path / f"case{cases}"
                out.mkdir()
                argv = [a.format(out=out, ds=dataset) for a in BASES[command]]
                if flag in argv:
                    i = argv.index(flag)
                    del argv[i:i + 2]
                argv += [flag, value]
                err = io.StringIO()
                signal.alarm(SECONDS)
                try:
                    with contextlib.redirect_stderr(err), \
                            contextlib.redirect_stdout(io.StringIO()):
                        status = main(argv)
                except _TooLong:
                    status = "still running"
                except SystemExit as exc:  # --help-like actions only
                    status = exc.code
                except BaseException as exc:  # noqa: BLE001 - what the test looks for
                    status = f"{type(exc).__name__}: {exc}"
                finally:
                    signal.alarm(0)
                said = [ln for ln in err.getvalue().splitlines() if ln.strip()
                        and ": note: " not in ln and not ln.startswith(("[", " "))
                        and "error" in ln]
                ok = (status in (0, 1, 2, 3) and "Traceback" not in err.getvalue()
                      and (status == 0 or len(said) == 1))
                if not ok:
                    problems.append((" ".join(argv[1:]), status, said[-2:]))
    finally:
        signal.signal(signal.SIGALRM, old)
    assert not problems, problems[:5]
