"""JSON Lines logs: one strict-JSON object per line, appended, flushed and fsynced, so that a
log survives a crash, ``kill -9`` or a reboot with every complete line in it.

One policy for every log of the project (sweep rows, benchmark history): a last line cut
short by a crash (no newline, or not JSON) is left out, and cut from the file when the writer
opens it again (``repair``); a bad line before the last is damage nobody should paper over,
refused with a one-line ValueError naming the file and the line.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from sim.io.files import atomic_write_bytes, json_text

__all__ = ["JsonLog"]


def _line(record: Mapping) -> bytes:
    return (json_text(record, indent=None) + "\n").encode("utf-8")


class JsonLog:
    """The JSON Lines file ``path``. ``accept(record)`` returns a line's record as the reader
    gets it (an old record brought up to date) or None where the line is not one (default:
    any JSON object); ``what`` names a record and ``remedy`` what to do, in messages."""

    def __init__(self, path: str | os.PathLike, *,
                 accept: Callable[[dict], dict | None] | None = None,
                 what: str = "a JSON object", remedy: str = "pass another file"):
        self.path = Path(path)
        self.accept = accept or (lambda record: record)
        self.what, self.remedy = what, remedy

    def _parse(self, line: bytes) -> dict | None:
        try:
            record = json.loads(line)
        except ValueError:
            return None
        return self.accept(record) if isinstance(record, dict) else None

    def load(self, *, repair: bool = False) -> list[dict]:
        """The records in file order ([] without a file). A last line without its newline or
        not valid (a crash while writing it) is left out, and with ``repair`` cut from the
        file; ValueError (one line) for a bad line before the last."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return []
        lines = data.split(b"\n")
        tail = lines.pop()  # b"" when the file ends with a newline
        records, good_bytes = [], 0
        for n, line in enumerate(lines, start=1):
            record = self._parse(line)
            if record is None:
                if n == len(lines) and not tail:  # a damaged last line
                    break
                raise ValueError(f"{self.path} line {n} is not {self.what}; remove that line "
                                 f"or {self.remedy}")
            records.append(record)
            good_bytes += len(line) + 1
        if repair and good_bytes < len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(good_bytes)
                fh.flush()
                os.fsync(fh.fileno())
        return records

    def append(self, record: Mapping) -> None:
        """Append ``record`` as one line, then flush and fsync."""
        line = _line(record)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            view = memoryview(line)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)

    def rewrite(self, records: Sequence[Mapping]) -> None:
        """Replace the file by ``records`` atomically."""
        atomic_write_bytes(self.path, b"".join(_line(r) for r in records))
