"""What made a result: the package's version, a fingerprint of its sources (so that two
processes, a client and a Dask worker, can tell whether they run the same code), and the git
commit of a checkout."""

from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path

__all__ = ["package_version", "package_fingerprint", "git_commit", "PACKAGES"]

#: the project's packages, whose sources make its fingerprint
PACKAGES = ("scenes", "sim", "stereo", "experiments")


def package_version(missing: str | None = "0+unknown") -> str | None:
    """The installed activestereo version (``missing`` when it is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("activestereo")
    except PackageNotFoundError:
        return missing


@functools.cache
def package_fingerprint() -> str:
    """"activestereo VERSION, sources SHA": the version and the first 12 hex digits of a
    sha256 over the Python sources of :data:`PACKAGES` as this process imports them (their
    paths relative to the packages' folder, and their bytes)."""
    import importlib

    digest = hashlib.sha256()
    for name in PACKAGES:
        root = Path(importlib.import_module(name).__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root.parent).as_posix().encode() + b"\0")
            digest.update(path.read_bytes())
    return f"activestereo {package_version()}, sources {digest.hexdigest()[:12]}"


def git_commit(root: Path | None = None) -> str | None:
    """The checkout's HEAD commit (with "+dirty" when files differ from it), or None."""
    root = root or Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")
