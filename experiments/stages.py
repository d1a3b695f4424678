"""Resumable experiment stages: each stage's result is written atomically to
``<out>/stages/<name>.json`` with a hash of everything that made it, and reused on a rerun
while the hash matches and the files it lists exist.

The hash covers the stage's name and inputs, the experiment's settings (not its output folder,
so a copied or moved results folder resumes), a version the experiment bumps when a stage's
computation changes, and the source of the code the numbers depend on.
"""

from __future__ import annotations

import hashlib
import json
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

from tqdm import tqdm

from sim.formats import atomic_write_text, write_json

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
    ``timings`` (s per stage, 0 for a reused one) and ``missing`` ({"stage", "what", "reason"}
    of the stages that did not end) fill in as stages run.
    """

    def __init__(self, out: Path, settings: dict, *, version: int, code: str,
                 label: str = "stage"):
        self.out = Path(out)
        self.dir = self.out / "stages"
        self.settings, self.version, self.code, self.label = settings, version, code, label
        self.timings: dict[str, float] = {}
        self.missing: list[dict] = []
        self.interrupted = False

    def _say(self, text: str) -> None:
        tqdm.write(f"[{self.label}] {text}")

    def run(self, name: str, inputs: dict, compute: Callable[[], tuple[dict, list]]) -> dict:
        """The result of stage ``name``: reused when up to date, else ``compute()`` ->
        (result, files written relative to ``out``), then saved."""
        key = settings_hash({"stage": name, "version": self.version, "code": self.code,
                             "inputs": inputs, "config": self.settings})
        path = self.dir / f"{name}.json"
        if path.is_file():
            try:
                saved = json.loads(path.read_text())
                files = saved.get("files", [])
                if saved.get("key") == key and all((self.out / f).is_file() for f in files):
                    self._say(f"{name}: up to date (reused)")
                    self.timings[name] = 0.0
                    return saved["result"]
            except (json.JSONDecodeError, KeyError, TypeError):
                pass  # damaged stage file: recompute
        self._say(f"{name} ...")
        t0 = time.perf_counter()
        result, files = compute()
        self.timings[name] = time.perf_counter() - t0
        write_json(path, {"key": key, "result": result, "files": sorted(files)})
        self._say(f"{name}: done in {self.timings[name]:.1f} s")
        return result

    def attempt(self, name: str, what: str,
                compute: Callable[[], tuple[dict, list]]) -> dict | None:
        """:meth:`run`, or None when the stage fails or the run was interrupted: then
        ``missing`` gets {"stage", "what", "reason"} and a failure's traceback goes to
        ``stages/<name>.error.txt``. After Ctrl-C (``interrupted``) later stages are skipped."""
        error_file = self.dir / f"{name}.error.txt"
        if self.interrupted:
            self.missing.append({"stage": name, "what": what,
                                 "reason": "not run: the run was interrupted"})
            return None
        t0 = time.perf_counter()
        try:
            result = self.run(name, {}, compute)
        except KeyboardInterrupt:
            self.interrupted = True
            self.missing.append({"stage": name, "what": what,
                                 "reason": f"stage {name} interrupted (Ctrl-C)"})
            return None
        except Exception as exc:  # a late stage's failure must not cost the finished ones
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
