"""One module per ``activestereo`` subcommand.

Each module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import os
from pathlib import Path


def output_file(option: str, path: str | os.PathLike, example_name: str) -> Path:
    """``path`` as a Path if a file can be written there (missing folders are created on
    writing); ValueError naming ``option`` otherwise (a folder, a file in the way, no write
    permission), suggesting ``<folder>/<example_name>`` for a folder."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option} {p} is a folder; pass a file path such as "
                         f"{p / example_name}")
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {p}: {parent} is a file, not a folder; pass a path through "
                         "folders")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {p}: cannot write in {parent}; pass a path you may write to")
    return p
