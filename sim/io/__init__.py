"""The files the project reads and writes, written atomically (a reader sees the old file or
the new one, never a mix): PFM and PNG images, Middlebury ``calib.txt``, PLY point clouds,
strict JSON and JSON Lines logs. Which file of a dataset folder holds what: :mod:`sim.dataset`
(``docs/dataset.md``)."""

from sim.io.calib_txt import read_calib_txt, write_calib_txt
from sim.io.files import (
    HOST,
    atomic_write_bytes,
    atomic_write_text,
    json_text,
    link_identical_files,
    process_running,
    write_json,
)
from sim.io.images import read_pfm, read_png, write_pfm, write_png
from sim.io.jsonl import JsonLog
from sim.io.ply import write_ply

__all__ = ["HOST", "process_running", "atomic_write_bytes", "atomic_write_text", "json_text",
           "write_json", "link_identical_files", "write_pfm", "read_pfm", "write_png",
           "read_png", "write_calib_txt", "read_calib_txt", "write_ply", "JsonLog"]
