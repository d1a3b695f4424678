"""A dataset's file list: the size and sha256 of every file, recorded in ``capture.json``,
which is sealed with a hash of itself (``docs/dataset.md``)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from sim.dataset.names import (
    CAPTURE_JSON,
    DATASET_FILES,
    FRAME_FOLDERS,
)
from sim.io import json_text, write_json


def file_record(path: str | os.PathLike) -> dict:
    """{"size": bytes, "sha256": hex digest} of the file ``path``."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            h.update(chunk)
            size += len(chunk)
    return {"size": size, "sha256": h.hexdigest()}


def our_files(root: Path) -> list[str]:
    """'/'-separated paths of the files in ``root`` that this contract names (without
    ``capture.json``): the top-level files and the NNNN frame files, sorted."""
    found = [name for name in DATASET_FILES if (root / name).is_file()]
    for name in FRAME_FOLDERS:
        folder = root / name
        if folder.is_dir():
            found += [f"{name}/{p.name}" for p in folder.iterdir()
                      if p.suffix in (".png", ".pfm") and p.stem.isdigit() and p.is_file()]
    return sorted(found)


def dataset_files(folder: str | os.PathLike) -> list[str]:
    """'/'-separated paths of every file of the dataset ``folder`` (``capture.json`` too),
    relative to it, sorted."""
    root = Path(folder)
    found = our_files(root)
    return sorted(found + [CAPTURE_JSON]) if (root / CAPTURE_JSON).is_file() else found


def file_list(folder: str | os.PathLike) -> dict:
    """``capture.json``'s ``files``: {path: :func:`file_record`} of every file of the dataset
    ``folder`` but ``capture.json``."""
    root = Path(folder)
    return {name: file_record(root / name) for name in our_files(root)}


RECORD_KEY = "record_sha256"


def _json_sha256(record: dict) -> str:
    """sha256 hex of ``record`` without its ``record_sha256``, as sorted-key compact JSON."""
    rest = {k: v for k, v in record.items() if k != RECORD_KEY}
    return hashlib.sha256(json.dumps(rest, sort_keys=True, separators=(",", ":"))
                          .encode()).hexdigest()


def write_sealed_json(path: str | os.PathLike, record: dict, *, strict: bool = True) -> Path:
    """Write the mapping ``record`` as JSON (:func:`sim.io.write_json`, ``strict`` as
    there) with one more key, ``record_sha256``: the sha256 of the rest as read back
    (:func:`sealed_json_intact` checks it). Returns the path."""
    loaded = json.loads(json_text(record, strict=strict))  # the record as it reads back
    loaded[RECORD_KEY] = _json_sha256(loaded)
    return write_json(path, loaded, strict=strict)


def sealed_json_intact(record: dict) -> bool:
    """Whether ``record`` (as read from a :func:`write_sealed_json` file) is unchanged."""
    return isinstance(record, dict) and record.get(RECORD_KEY) == _json_sha256(record)


def write_file_list(folder: str | os.PathLike) -> Path:
    """Record the files now in the dataset ``folder`` in its ``capture.json`` (created when
    absent): for a folder assembled or edited by hand. Returns ``capture.json``'s path."""
    root = Path(folder)
    cap = root / CAPTURE_JSON
    meta = read_capture_json(root) if cap.is_file() else {}
    meta["files"] = file_list(root)
    return write_sealed_json(cap, meta)


RENDER_AGAIN = "render it again (activestereo render, or reproduce for its datasets)"


def read_capture_json(root: Path) -> dict:
    cap = root / CAPTURE_JSON
    try:
        meta = json.loads(cap.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{cap}: not valid JSON ({type(exc).__name__} at byte "
                         f"{getattr(exc, 'pos', getattr(exc, 'start', '?'))}); "
                         f"{RENDER_AGAIN}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{cap}: not a JSON object; {RENDER_AGAIN}")
    return meta
