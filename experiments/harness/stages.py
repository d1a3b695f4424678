"""Resumable experiment stages: each stage's result is written atomically to
``<out>/stages/<name>.json`` with a hash of everything that made it, the size and sha256 of
every file it wrote, the seconds it took, and a sha256 of the whole record; it is reused on a
rerun while the hash matches and the record and every file are as written. Anything else (a
damaged or older stage file, a file missing, truncated or changed) recomputes the stage, with
one line saying why.

The hash covers the stage's name and inputs, the experiment's settings (not its output folder,
so a copied or moved results folder resumes), a version the experiment bumps when a stage's
computation changes, and the source of the code the numbers depend on.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import math
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path, PurePosixPath

from tqdm import tqdm

from experiments.harness.interrupts import is_interrupt
from sim.dataset import file_record, sealed_json_intact, write_sealed_json
from sim.io import atomic_write_text

#: errors of the disk itself: after one, the remaining stages are not run
_FATAL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS})

__all__ = ["StageStore", "code_fingerprint", "settings_hash"]


def code_fingerprint(roots: Iterable[Path]) -> str:
    """16 hex digits of sha256 over the ``*.py`` files under ``roots`` (folders, searched
    recursively, or single files), in sorted order."""
    h = hashlib.sha256()
    for root in roots:
        root = Path(root)
        for path in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def settings_hash(obj) -> str:
    """16 hex digits of sha256 over ``obj`` as sorted-key JSON."""
    text = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class StageStore:
    """The stages of one experiment run in folder ``out``.

    ``settings``: the experiment's JSON-able settings (without its output folder); ``version``
    and ``code``: see the module docstring; ``label``: the prefix of progress lines.
    ``timings`` (s each stage took in this run, 0 for a reused one), ``computed_s`` (s each
    finished stage took when it was computed, in this run or the one whose result is reused)
    and ``missing`` ({"stage", "what", "reason"} of the stages that did not end) fill in as
    stages run.
    """

    def __init__(self, out: Path, settings: dict, *, version: int, code: str,
                 label: str = "stage"):
        self.out = Path(out)
        self.dir = self.out / "stages"
        self.settings, self.version, self.code, self.label = settings, version, code, label
        self.timings: dict[str, float] = {}
        self.computed_s: dict[str, float] = {}
        self.missing: list[dict] = []
        self.interrupted = False
        self.stopped = ""  # why later stages are not run (a full or read-only disk)

    def _say(self, text: str) -> None:
        tqdm.write(f"[{self.label}] {text}")

    def run(self, name: str, inputs: dict, compute: Callable[[], tuple[dict, list]]) -> dict:
        """The result of stage ``name``: reused when up to date, else ``compute()`` ->
        (result, files written relative to ``out``), then saved."""
        key = settings_hash({"stage": name, "version": self.version, "code": self.code,
                             "inputs": inputs, "config": self.settings})
        path = self.dir / f"{name}.json"
        saved, stale = self._saved(path, key)
        if saved is not None:
            self._say(f"{name}: up to date (reused)")
            self.timings[name] = 0.0
            self.computed_s[name] = saved["computed_s"]
            return saved["result"]
        self._say(f"{name} ..." + (f" (recomputing: {stale})" if stale else ""))
        t0 = time.perf_counter()
        result, files = compute()
        seconds = time.perf_counter() - t0
        self.timings[name] = self.computed_s[name] = seconds
        records = {str(PurePosixPath(f)): file_record(self.out / f) for f in sorted(set(files))}
        # strict=False: NaN stays NaN when the result is read back (only this package reads it)
        write_sealed_json(path, {"key": key, "result": result, "files": records,
                                 "computed_s": seconds}, strict=False)
        self._say(f"{name}: done in {seconds:.1f} s")
        return result

    def _saved(self, path: Path, key: str) -> tuple[dict | None, str | None]:
        """(the saved stage, None) when it can be reused, else (None, why not; None when
        there is no stage file)."""
        if not path.is_file():
            return None, None
        where = path.relative_to(self.out) if path.is_relative_to(self.out) else path
        try:
            saved = json.loads(path.read_bytes())
        except (OSError, ValueError) as exc:  # JSONDecodeError and UnicodeDecodeError too
            return None, f"{where} is damaged ({type(exc).__name__})"
        older = f"{where} is damaged or from an older version"
        if not isinstance(saved, dict) or not isinstance(saved.get("files"), dict):
            return None, f"{older} (no file sizes and checksums)"
        if not sealed_json_intact(saved) or not isinstance(saved.get("result"), dict):
            return None, f"{where} was changed after it was written (record_sha256)"
        seconds = saved.get("computed_s")
        if (isinstance(seconds, bool) or not isinstance(seconds, (int, float))
                or not math.isfinite(seconds) or seconds < 0):
            return None, f"{older} (no compute time)"
        if saved.get("key") != key:
            return None, "its inputs, settings or code changed"
        for name, record in sorted(saved["files"].items()):
            parts = PurePosixPath(name).parts
            if (not isinstance(record, dict) or not parts or PurePosixPath(name).is_absolute()
                    or ".." in parts):
                return None, f"{older} (its file list)"
            file = self.out / name
            try:
                size = file.stat().st_size if file.is_file() else None
            except OSError:
                size = None
            if size is None:
                return None, f"{name} is missing"
            if size != record.get("size"):
                return None, f"{name} has {size} bytes, {record.get('size')} when written"
            if file_record(file)["sha256"] != record.get("sha256"):
                return None, f"{name} changed since it was written (sha256)"
        return saved, None

    def attempt(self, name: str, what: str,
                compute: Callable[[], tuple[dict, list]]) -> dict | None:
        """:meth:`run`, or None when the stage fails or the run was interrupted: then
        ``missing`` gets {"stage", "what", "reason"} and a failure's traceback goes to
        ``stages/<name>.error.txt``. After Ctrl-C (``interrupted``) later stages are skipped."""
        error_file = self.dir / f"{name}.error.txt"
        if self.interrupted or self.stopped:
            self.missing.append({"stage": name, "what": what,
                                 "reason": f"not run: {self.stopped or 'the run was interrupted'}"})
            return None
        t0 = time.perf_counter()
        try:
            result = self.run(name, {}, compute)
        except (KeyboardInterrupt, Exception) as exc:
            if is_interrupt(exc):  # Ctrl-C, in Python or inside a numba kernel
                self.interrupted = True
                self.missing.append({"stage": name, "what": what,
                                     "reason": f"stage {name} interrupted (Ctrl-C)"})
                return None
            # a late stage's failure must not cost the finished ones
            if isinstance(exc, OSError) and exc.errno in _FATAL_ERRNOS:
                # the disk, not the stage: every later stage would fail the same way
                self.stopped = f"stage {name} could not write: {exc.strerror or exc}"
            with contextlib.suppress(OSError):
                atomic_write_text(error_file, traceback.format_exc())
            first = (str(exc).strip().splitlines() or [""])[0]
            reason = (f"stage {name} failed: {type(exc).__name__}"
                      + (f": {first}" if first else "")
                      + f" (traceback in {error_file.relative_to(self.out)})")
            self.timings[name] = time.perf_counter() - t0
            self._say(f"{name}: FAILED after {self.timings[name]:.1f} s: "
                      f"{type(exc).__name__}: {first}")
            self.missing.append({"stage": name, "what": what, "reason": reason})
            return None
        error_file.unlink(missing_ok=True)
        return result
