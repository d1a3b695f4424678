"""One module per ``activestereo`` subcommand.

Each module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Shared here: :class:`CommandError` (one line for the user and an exit status), the checks of
paths before any work (:func:`output_file`, :func:`output_folder`, :func:`input_file`,
:func:`input_folder`), and :func:`writing` / :func:`reading`, which turn an OSError into one
line naming the option and the path. Exit statuses: 2 for bad input, 1 for a failure of the
environment (permissions, a read-only or full disk, I/O, memory), 130 after Ctrl-C.
"""

from __future__ import annotations

import errno
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: exit statuses: bad input (what was passed) and a failure of the environment (disk,
#: permissions); 130 after Ctrl-C, as a shell reports SIGINT
BAD_INPUT, ENVIRONMENT, INTERRUPTED = 2, 1, 130
#: exit status of a command that ran to its end while part of its work failed (a sweep whose
#: points failed: their error rows are kept and a rerun retries them)
PARTLY_FAILED = 3


class CommandError(Exception):
    """A failure the user can act on: ``message`` (one line, naming what was wrong and what
    to pass) and the exit ``status``."""

    def __init__(self, message: str, status: int = BAD_INPUT):
        super().__init__(message)
        self.status = status


# errno -> (what went wrong, what to do when writing, what to do when reading or None for the
# same)
_OS_ERRORS = {
    errno.ENOSPC: ("no space left on the disk", "free some space or pass a path on another "
                   "disk", None),
    errno.EDQUOT: ("disk quota exceeded", "free some space or pass a path on another disk",
                   None),
    errno.EROFS: ("read-only file system", "pass a path on a writable disk", None),
    errno.EACCES: ("permission denied", "pass a path you may write to",
                   "pass a file you may read"),
    errno.EPERM: ("operation not permitted", "pass a path you may write to",
                  "pass a file you may read"),
    errno.EIO: ("input/output error", "check the disk, then run the command again",
                "check the disk or pass another file"),
    errno.EMFILE: ("too many open files", "raise the limit (ulimit -n) and run it again", None),
    errno.ENFILE: ("too many open files in the system", "close other programs and run it again",
                   None),
    errno.EISDIR: ("it is a folder", "pass a file path", None),
    errno.ENOTDIR: ("a part of the path is a file, not a folder",
                    "pass a path through folders", None),
    errno.ENOENT: ("no such file or folder", "check the path", None),
    errno.ENAMETOOLONG: ("the name is too long", "pass a shorter path", None),
    errno.ELOOP: ("too many symbolic links", "pass a path without a link loop", None),
    errno.EEXIST: ("it already exists", "pass another path", None),
}
#: errnos that mean the path passed was wrong (exit 2); every other one is the environment's
_BAD_PATH_ERRNOS = {errno.EISDIR, errno.ENOTDIR, errno.ENOENT, errno.ENAMETOOLONG, errno.ELOOP,
                    errno.EEXIST}
# the temporary name of sim.io.atomic_write_bytes: ".<name>.<8 random chars>.tmp"
_TEMP_NAME = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")


def real_file_name(name: str | os.PathLike) -> str:
    """The file an atomic write's temporary file stands for, else ``name`` unchanged."""
    p = Path(name)
    m = _TEMP_NAME.match(p.name)
    return str(p.with_name(m.group("name"))) if m else str(name)


def os_error_status(exc: OSError) -> int:
    """BAD_INPUT for an error of the path passed (missing, a folder where a file goes, a file
    where a folder goes), ENVIRONMENT otherwise (permissions, read-only or full disk, I/O)."""
    if exc.errno is None:  # raised by our own code with a message: classify by its type
        bad_path = (FileNotFoundError, IsADirectoryError, NotADirectoryError, FileExistsError)
        return BAD_INPUT if isinstance(exc, bad_path) else ENVIRONMENT
    return BAD_INPUT if exc.errno in _BAD_PATH_ERRNOS else ENVIRONMENT


def _reason_and_hint(exc: OSError, action: str) -> tuple[str, str]:
    """(what went wrong, what to do) for ``exc`` met while trying to ``action`` a path."""
    reason, write_hint, read_hint = _OS_ERRORS.get(
        exc.errno, ((exc.strerror or str(exc)).lower(), "check the path and the disk", None))
    if action == "read":
        return reason, read_hint or write_hint
    if action == "use" and exc.errno in (errno.EACCES, errno.EPERM):
        return reason, "pass a path you may read and write"
    return reason, write_hint


def describe_os_error(exc: OSError, *, option: str | None = None,
                      path: str | os.PathLike | None = None, action: str = "write") -> CommandError:
    """One line for ``exc``: "[OPTION] PATH: cannot ACTION [FILE]: what went wrong; what to
    do", with the exit status of :func:`os_error_status`. ``path``: what the user passed
    (default: the file the error names); ``action``: "write", "read" or "use"."""
    if exc.errno is None:
        return CommandError(" ".join(str(exc).split()), os_error_status(exc))
    reason, hint = _reason_and_hint(exc, action)
    named = real_file_name(exc.filename) if exc.filename is not None else None
    where = str(path) if path is not None else (named or "")
    inner = f" {named}" if named and path is not None and Path(named) != Path(path) else ""
    head = " ".join(part for part in (option, where) if part)
    return CommandError(f"{head + ': ' if head else ''}cannot {action}{inner}: {reason}; "
                        f"{hint}", os_error_status(exc))


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists."""
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_can_create_in(option: str, path: Path, folder: Path) -> None:
    """CommandError (exit 1) unless a file can be created in the existing ``folder``, tried
    for real: permission bits do not stop root, but a read-only mount, /proc and /sys do."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".activestereo-write-test-")
    except OSError as exc:
        if exc.errno == errno.ENOENT:  # an existing folder that takes no files: /proc
            reason, hint = ("it takes no new files (a virtual file system such as /proc)",
                            "pass a path on a disk")
        else:
            reason, hint = _reason_and_hint(exc, "write")
        raise CommandError(f"{option} {path}: cannot create files in {folder}: {reason}; "
                           f"{hint}", ENVIRONMENT) from None
    os.close(fd)
    os.unlink(probe)


def output_file(option: str, path: str | os.PathLike, example_name: str) -> Path:
    """``path`` as a Path if a file can be written there (missing folders are created on
    writing). Otherwise CommandError naming ``option``: exit 2 for a folder there (suggesting
    ``<folder>/<example_name>``) or a file in the way, exit 1 where files cannot be created
    (permissions, a read-only disk)."""
    p = Path(path)
    if p.is_dir():
        raise CommandError(f"{option} {p} is a folder; pass a file path such as "
                           f"{p / example_name}")
    parent = _nearest_existing(p.parent)
    if not parent.is_dir():
        raise CommandError(f"{option} {p}: {parent} is a file, not a folder; pass a path "
                           "through folders")
    _check_can_create_in(option, p, parent)
    return p


def output_folder(option: str, path: str | os.PathLike) -> Path:
    """``path`` as a Path if a folder can be written there (created if absent); otherwise
    CommandError naming ``option`` (exit 2 for a file in the way, 1 where files cannot be
    created)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CommandError(f"{option} {p} is a file; pass a folder (created if absent)")
    parent = _nearest_existing(p)
    if not parent.is_dir():
        raise CommandError(f"{option} {p}: {parent} is a file, not a folder; pass a path "
                           "through folders")
    _check_can_create_in(option, p, parent)
    return p


def input_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path if it is a file; CommandError (exit 2) for a folder or nothing
    there. ``what`` names the file expected ("disparity PFM")."""
    p = Path(path)
    if p.is_dir():
        raise CommandError(f"{p} is a folder; pass the path of a {what} file")
    if not p.exists():
        raise CommandError(f"{p}: no such {what} file; check the path")
    if not p.is_file():  # a FIFO, a socket, a device: reading it may never end
        raise CommandError(f"{p} is not a regular file (a pipe, socket or device); pass the "
                           f"path of a {what} file")
    return p


def input_folder(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path if it is a folder; CommandError (exit 2) for a file or nothing
    there. ``what`` names the folder expected ("dataset")."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CommandError(f"{p} is a file; pass a {what} folder")
    if not p.exists():
        raise CommandError(f"{p}: no such {what} folder; check the path")
    return p


@contextmanager
def reading(path: str | os.PathLike, *, option: str | None = None) -> Iterator[None]:
    """Around the reading of ``path`` (a file or a folder): an OSError becomes a CommandError
    naming it (exit 2 for a missing file or a folder where a file goes, 1 for permissions
    and I/O errors)."""
    try:
        yield
    except BrokenPipeError:  # stdout's reader went away: not this file's failure
        raise
    except OSError as exc:
        raise describe_os_error(exc, option=option, path=path, action="read") from None


@contextmanager
def writing(option: str, path: str | os.PathLike, *, whole: bool = True) -> Iterator[None]:
    """Around the writing of ``option``'s output ``path``: an OSError becomes a CommandError
    naming both. ``whole``: the output is written at once (one atomic file); False for a
    folder written file by file, whose interruption (Ctrl-C) is then reported as possibly
    incomplete."""
    try:
        yield
    except BrokenPipeError:  # stdout's reader went away: not this file's failure
        raise
    except OSError as exc:
        raise describe_os_error(exc, option=option, path=path) from None
    except KeyboardInterrupt:
        if whole:
            raise
        raise CommandError(f"interrupted while writing {option} {path}: it may be incomplete; "
                           "run the command again to rewrite it", INTERRUPTED) from None
