"""A sweep folder's records: DIR/rows.jsonl (one row per point, appended as points finish) and
DIR/sweep.json (the config, the point keys in order, the counts)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from sim.io.jsonl import JsonLog

__all__ = ["ROWS_FILE", "SUMMARY_FILE", "RowLog", "read_rows", "read_summary", "without_timing"]

ROWS_FILE = "rows.jsonl"
SUMMARY_FILE = "sweep.json"


class RowLog(JsonLog):
    """``DIR/rows.jsonl``: rows appended one line each, flushed and fsynced; a crash's torn
    last line is dropped, any other bad line refused (:class:`sim.io.JsonLog`)."""

    def __init__(self, folder: str | os.PathLike):
        super().__init__(Path(folder) / ROWS_FILE, accept=_parse_row,
                         what="a row of a sweep (a JSON object with key and status)",
                         remedy="pass another folder")


def _parse_row(row: dict) -> dict | None:
    if not isinstance(row.get("key"), str) or "status" not in row:
        return None
    params = row.get("params")
    if isinstance(params, dict) and "scene" in params and "engine" in params:
        from experiments.harness.parameters import LATER_PARAMETERS  # a point of before them

        for name, before in LATER_PARAMETERS.items():
            params.setdefault(name, before)
    return row


def read_summary(folder: str | os.PathLike) -> dict:
    """``DIR/sweep.json`` as a dict; FileNotFoundError if the folder holds no sweep,
    ValueError (one line) if the file is damaged."""
    path = Path(folder) / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{folder}: no {SUMMARY_FILE}, so not a sweep folder; pass the "
                                "--out folder of activestereo sweep") from None
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"{path} is not valid JSON; run the sweep again to rewrite it") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("keys"), list):
        raise ValueError(f"{path} has no list of point keys; run the sweep again to rewrite it")
    return summary


def read_rows(folder: str | os.PathLike, *, keys: Sequence[str] | None = None,
              include_others: bool = False) -> list[dict]:
    """The rows of a sweep folder, one per point (the last row of a key wins), sorted by the
    expansion order (``keys``, default: sweep.json's); rows of keys not in that order (an
    earlier config's) are left out, or with ``include_others`` appended in file order."""
    if keys is None:
        keys = read_summary(folder)["keys"]
    by_key = {}
    for row in RowLog(folder).load():
        by_key[row["key"]] = row
    rank = {k: i for i, k in enumerate(keys)}
    rows = sorted((r for k, r in by_key.items() if k in rank), key=lambda r: rank[r["key"]])
    if include_others:
        rows += [r for k, r in by_key.items() if k not in rank]
    return rows


def without_timing(rows: Sequence[Mapping]) -> list[dict]:
    """``rows`` without their ``timing`` (what may differ between two runs of a sweep)."""
    return [{k: v for k, v in r.items() if k != "timing"} for r in rows]
