"""The ``activestereo`` command line: parses, calls library functions, writes files."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# subcommand name -> module under experiments.commands
COMMANDS = {
    "patterns": "patterns",
    "uniqueness": "uniqueness",
    "render": "render",
    "match": "match",
    "eval": "evaluate",
    "reproduce": "reproduce",
}


def version_text() -> str:
    """"activestereo X.Y.Z (mitsuba A.B.C; the render backend it would pick)": versions from
    the installed packages' metadata and a library search, without importing mitsuba."""
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str | None:
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    from sim.backend import ENV_VARIANT, find_libllvm

    mitsuba = installed("mitsuba")
    renderer = f"mitsuba {mitsuba}" if mitsuba else "mitsuba not installed"
    forced = os.environ.get(ENV_VARIANT, "").strip()
    if forced:
        backend = f"variant {forced} from ${ENV_VARIANT}"
    else:
        lib = find_libllvm()
        backend = (f"{os.path.basename(lib)} found: llvm_ad_mono unless a CUDA GPU works"
                   if lib else "no libLLVM 16-20 found: scalar variant unless a CUDA GPU works")
    return f"activestereo {installed('activestereo') or 'unknown'} ({renderer}; {backend})"


class _VersionAction(argparse.Action):
    """``--version``: print :func:`version_text` and exit 0 (computed only when asked)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print the version (package, mitsuba, render backend) and exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


_OS_ERROR_HINTS = {
    IsADirectoryError: "; pass a file path, not a folder",
    NotADirectoryError: "; a part of the path is a file, pass a path through folders",
    PermissionError: "; pass a path you may read or write",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="activestereo",
        description="Simulated active-stereo rig and evaluation harness.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"experiments.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        # Bad input: one clear line, no traceback.
        print(f"activestereo {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        # A path that cannot be read or written (permissions, a folder where a file goes)
        where = f"{exc.filename}: " if exc.filename else ""
        hint = _OS_ERROR_HINTS.get(type(exc), "")
        print(f"activestereo {args.command}: error: {where}{exc.strerror or exc}{hint}",
              file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (`activestereo eval ... | head`): stop quietly.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
