"""The dataset of a point (:mod:`experiments.harness.parameters`): a folder to match instead of a
render (ours, MiddEval3, Middlebury 2014, or a shipped real pair, ``real:NAME``), the cost it
is matched with when the point names none, and the fingerprint of its content that keys the
point."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["check_dataset", "default_cost", "dataset_fingerprint", "FOREIGN_DATASET_COST"]

#: the default cost of a dataset that activestereo did not render (real cameras: the two views
#: differ in exposure and response, which SAD pays for and zncc does not; docs/evaluation.md)
FOREIGN_DATASET_COST = "zncc"


def check_dataset(p: dict, given: Mapping, render_parameters: Iterable[str]) -> None:
    """A dataset point: an existing dataset folder (``real:NAME`` resolved to its folder), and
    none of ``render_parameters`` given (they are set to None: the folder's frames were
    rendered already)."""
    from experiments.harness.real_pairs import resolve_dataset
    from sim.dataset.foreign import is_dataset_folder

    path = p["dataset"] = resolve_dataset(p["dataset"])
    if not os.path.isdir(path) or not is_dataset_folder(Path(path)):
        raise ValueError(f"dataset: no dataset folder {path!r}; pass a folder with calib.txt "
                         "and im0/im1 images (activestereo render writes one)")
    for name in render_parameters:
        if given.get(name) is not None:
            raise ValueError(f"{name}: applies to rendered points; leave it out with dataset "
                             f"(its frames are rendered already)")
        p[name] = None


def default_cost(dataset: str | os.PathLike | None) -> str:
    """The cost a point or ``match`` uses when none is given: ``sad`` (the paper's protocol)
    for a render of ours (``capture.json`` there, or no dataset: a rendered point), else
    :data:`FOREIGN_DATASET_COST`."""
    from sim.dataset.names import CAPTURE_JSON

    if dataset is None or (Path(dataset) / CAPTURE_JSON).is_file():
        return "sad"
    return FOREIGN_DATASET_COST


def dataset_fingerprint(folder) -> str:
    """sha256 of what a dataset point reads from ``folder`` that names its content: its
    ``capture.json`` (the renders' record, checksums of every file included), else its
    ``calib.txt`` and ground-truth disparity files."""
    from sim.dataset.names import CALIB, CAPTURE_JSON

    root = Path(folder)
    digest = hashlib.sha256()
    files = [root / CAPTURE_JSON] if (root / CAPTURE_JSON).is_file() else [
        root / CALIB, *sorted(root.glob("disp0*.pfm"))]
    for f in files:
        digest.update(f.name.encode() + b"\0")
        if f.is_file():
            digest.update(f.read_bytes())
    return digest.hexdigest()
