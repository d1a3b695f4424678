"""``python -m experiments.labs ...``: the same as ``activestereo lab ...``; the old
``python -m experiments.labs window|temporal DATASET --out DIR`` is
``activestereo lab sweep window|temporal DATASET --out DIR``."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Run ``activestereo lab`` with ``argv`` (the old sweep form included); returns the
    exit status."""
    from experiments.cli import main as cli_main

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("window", "temporal"):
        argv = ["sweep", *argv]
    return cli_main(["lab", *argv])


if __name__ == "__main__":
    raise SystemExit(main())
