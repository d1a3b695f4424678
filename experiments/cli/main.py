"""The ``activestereo`` command line: parses, calls library functions, writes files."""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys

from experiments.cli.common import (
    BAD_INPUT,
    ENVIRONMENT,
    INTERRUPTED,
    CommandError,
    describe_os_error,
)
from experiments.harness.interrupts import is_interrupt

# subcommand name -> module under experiments.cli
COMMANDS = {
    "patterns": "patterns",
    "uniqueness": "uniqueness",
    "presets": "presets",
    "render": "render",
    "match": "match",
    "decode": "decode",
    "eval": "evaluate",
    "bench": "bench",
    "compare": "compare",
    "sweep": "sweep",
    "plot": "plot",
    "reproduce": "reproduce",
    "lab": "lab",
    "pipeline": "pipeline",
    "subpixel": "subpixel",
    "cache": "cache",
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


class CommandParser(argparse.ArgumentParser):
    """argparse with one-line errors ("activestereo CMD: error: --seed must be an integer >=
    0, got -1") and values that start with "-" taken as values when they look like numbers
    or number-like lists (``--window -5x5``, ``--max-disp -inf``, ``--projector-offset
    -0.1,0,0``), to be refused by the option's type with its own message."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse's own pattern (3.11) takes only "-3" and "-.5" as values; this attribute
        # is what it consults, before any option is added
        self._negative_number_matcher = re.compile(r"^-(\.?\d|inf|nan)", re.IGNORECASE)

    def error(self, message: str):
        message = " ".join(message.split())
        # "argument --seed: must be ..." -> "--seed must be ..."
        m = re.match(r"argument (\S+?): (.*)$", message)
        if m:
            option, rest = m.groups()
            if rest.startswith("must "):
                message = f"{option} {rest}"
            elif rest == "expected one argument":  # none, or one that starts with "-"
                message = (f"{option} needs a value; pass one after it, and one that starts "
                           f"with '-' as {option}=VALUE")
            elif rest.startswith(option + " "):
                message = rest
            else:
                message = f"{option}: {rest}"
        if "pass " not in message and " must " not in message:
            message += f"; see {self.prog} --help"
        self.exit(BAD_INPUT, f"{self.prog}: error: {message}\n")


# what makes each command's arrays big, for the message of a MemoryError
SIZE_OPTIONS = {
    "patterns": "a smaller --width/--height or fewer planes",
    "uniqueness": "a smaller --width/--height, --wt or range",
    "render": "a smaller --scale, fewer --frames or a smaller --spp",
    "match": "a smaller dataset, --max-disp or fewer --frames",
    "eval": "a smaller disparity map and dataset",
    "reproduce": "a smaller --scale, fewer --trials or fewer --frames",
}


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(
        prog="activestereo",
        description="Simulated active-stereo rig and evaluation harness.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"experiments.cli.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _parser=p)
    return parser


def _say(command: str | None, message: str) -> None:
    """Print "activestereo CMD: error: MESSAGE" as one line on stderr."""
    prog = f"activestereo {command}" if command else "activestereo"
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr)


def _stop_quietly_on_broken_pipe() -> int:
    """The reader of stdout went away (``activestereo eval ... | head``): point stdout at
    /dev/null so that the flush at exit raises nothing, and return 141 (128 + SIGPIPE)."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (AttributeError, OSError, ValueError):  # stdout is no file (captured in tests)
        pass
    return 141


def run_command(args) -> int:
    """Run the parsed command; every failure the user can act on becomes one line on stderr
    and an exit status: 2 bad input, 1 the environment (permissions, a read-only or full
    disk, I/O, memory), 130 Ctrl-C."""
    command = args.command
    try:
        return int(args._run(args) or 0)
    except BrokenPipeError:  # before OSError, its base class
        return _stop_quietly_on_broken_pipe()
    except (KeyboardInterrupt, SystemError) as exc:
        if not is_interrupt(exc):  # Ctrl-C inside a numba kernel comes back as a SystemError
            raise
        # every output is written atomically (a temporary file renamed into place), and the
        # commands that write a folder file by file say so themselves (CommandError below)
        _say(command, "interrupted; nothing half-written was left")
        return INTERRUPTED
    except CommandError as exc:
        _say(command, str(exc))
        return exc.status
    except MemoryError as exc:  # numpy's ArrayMemoryError too: "Unable to allocate 8 TiB ..."
        what = str(exc).rstrip(".") or "an array did not fit"
        _say(command, f"out of memory: {what}; pass {SIZE_OPTIONS.get(command, 'smaller sizes')}")
        return ENVIRONMENT
    except OSError as exc:
        error = describe_os_error(exc, action="use")
        _say(command, str(error))
        return error.status
    except ValueError as exc:
        _say(command, str(exc))
        return BAD_INPUT


def _children() -> bool:
    """Whether this process has child processes (a sweep's pool, a bench's busy loops, a lab):
    those are ended by its own exit path, so it must not be skipped. True where Linux's /proc
    cannot tell."""
    try:
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/children", encoding="ascii") as fh:
                if fh.read().strip():
                    return True
    except OSError:
        return True
    return False


def _watch_ctrl_c(command: str) -> None:
    """In the command's own process: end it at once (exit 130, the usual line) on a Ctrl-C
    that lands while an engine kernel runs. numba cannot stop a kernel, and Python runs its
    SIGINT handler only when the kernel returns (an 8-path SGM of 2560 x 1920 runs 17 s);
    nothing is being written then. Python's C-level handler writes each signal's number to
    the wakeup fd at once, and this thread reads it (the kernels release the GIL)."""
    import threading

    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    try:
        signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    except ValueError:  # not the main thread
        return

    def watch():
        while True:
            try:
                got = os.read(read_end, 64)
            except OSError:
                return
            if not got:
                return
            policy = sys.modules.get("stereo.numba_policy")
            if signal.SIGINT in got and policy is not None and policy.in_kernel() \
                    and not _children():
                _say(command, "interrupted; nothing half-written was left")
                sys.stderr.flush()
                os._exit(INTERRUPTED)

    threading.Thread(target=watch, name="activestereo-ctrl-c", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    """The ``activestereo`` command: returns the exit status (2 for a bad command line too);
    --help and --version exit with SystemExit(0), as argparse does."""
    from experiments.cli.vocabulary import modernize

    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(modernize(sys.argv[1:] if argv is None
                                                         else argv))
        if extra:  # said by the subcommand's parser, so the line names the command
            args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:
        if exc.code in (0, None):  # --help, --version
            raise
        return exc.code if isinstance(exc.code, int) else BAD_INPUT
    except KeyboardInterrupt:  # while importing the commands
        _say(None, "interrupted; nothing was written")
        return INTERRUPTED
    if argv is None:
        _watch_ctrl_c(args.command)
    status = run_command(args)
    if argv is None:  # the command's own process, its work done and written: a Ctrl-C from
        # here on (exit handlers, shutdown) ends it as SIGINT does, not with a traceback
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if status == INTERRUPTED and not _children():
            # after Ctrl-C, with every file written or removed: not waiting for Mitsuba's and
            # numba's teardown (0.5-0.8 s)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(status)
    return status

