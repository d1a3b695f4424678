"""Real stereo pairs that installed packages ship, as Middlebury 2014 folders every command
reads (``match``, ``eval``, a point's or a benchmark case's ``dataset``).

``dataset: real:motorcycle`` (or ``activestereo match real:motorcycle``) names the Middlebury
2014 *Motorcycle* pair at quarter size (741 x 500), with its ground truth, as scikit-image ships
it (``skimage.data.stereo_motorcycle``; ``pip install scikit-image``). The folder is written
once, whole or not at all, under the cache (``<cache>/real-pairs/NAME-<package version>``):
``im0.png``, ``im1.png`` (colour, as Middlebury's), ``disp0.pfm`` (inf = no ground truth) and
``calib.txt`` with the calibration scikit-image states for the down-sampled images.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["PREFIX", "PAIRS", "is_real_pair", "real_pair_folder", "resolve_dataset"]

PREFIX = "real:"

#: name: (what it is, the package that ships it)
PAIRS = {
    "motorcycle": ("Middlebury 2014 Motorcycle at quarter size (741 x 500), ground truth "
                   "included, from scikit-image", "scikit-image"),
}

# skimage.data.stereo_motorcycle's docstring: the calibration of the down-sampled images
_MOTORCYCLE_F, _MOTORCYCLE_CX, _MOTORCYCLE_CY = 994.978, 311.193, 254.877
_MOTORCYCLE_DOFFS, _MOTORCYCLE_BASELINE_MM = 31.086, 193.001
# the ground truth's largest disparity is 59.9 px: 64, a multiple of 16 (OpenCV's rule)
_MOTORCYCLE_NDISP = 64


def is_real_pair(dataset: str | os.PathLike | None) -> bool:
    """Whether ``dataset`` names a shipped pair (``real:NAME``)."""
    return isinstance(dataset, str) and dataset.startswith(PREFIX)


def _motorcycle_version() -> str:
    """The version of scikit-image, which ships the pair; ValueError when it is missing."""
    try:
        import skimage
    except ImportError:
        raise ValueError("dataset real:motorcycle: needs scikit-image (pip install "
                         "scikit-image; ./run.sh test installs it)") from None
    return skimage.__version__


def _motorcycle():
    """(left RGB uint8, right RGB uint8, disparity float32 (not finite: no ground truth),
    calib)."""
    from skimage import data

    left, right, disp = data.stereo_motorcycle()
    k0 = np.array([[_MOTORCYCLE_F, 0, _MOTORCYCLE_CX], [0, _MOTORCYCLE_F, _MOTORCYCLE_CY],
                   [0, 0, 1]])
    k1 = k0.copy()
    k1[0, 2] += _MOTORCYCLE_DOFFS
    h, w = disp.shape[:2]
    calib = {"cam0": k0, "cam1": k1, "doffs": _MOTORCYCLE_DOFFS,
             "baseline": _MOTORCYCLE_BASELINE_MM, "width": w, "height": h,
             "ndisp": _MOTORCYCLE_NDISP}
    return left, right, np.asarray(disp, np.float32), calib


#: name: (the version of the package that ships it, the loader of its images)
_SOURCES = {"motorcycle": (_motorcycle_version, _motorcycle)}


def real_pair_folder(name: str, cache_dir: str | os.PathLike | None = None) -> Path:
    """The Middlebury 2014 folder of the shipped pair ``name`` (a key of :data:`PAIRS`),
    written on first use (into a temporary sibling, then renamed: never half there).
    ValueError naming the pairs for an unknown name or a missing package."""
    if name not in PAIRS:
        raise ValueError(f"dataset {PREFIX}{name}: unknown real pair {name!r}; the shipped "
                         f"ones are {', '.join(PREFIX + k for k in PAIRS)}")
    import cv2

    from sim.cache import default_cache_dir
    from sim.dataset.names import CALIB, LEFT_IMAGE, MIDDLEBURY_DISP_LEFT, RIGHT_IMAGE
    from sim.io.calib_txt import write_calib_txt
    from sim.io.images import write_pfm

    version, load = _SOURCES[name]
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    target = root / "real-pairs" / f"{name}-{version()}"
    if target.is_dir():  # written before: the images are not read again
        return target
    left, right, disp, calib = load()
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        for file, rgb in ((LEFT_IMAGE, left), (RIGHT_IMAGE, right)):
            if not cv2.imwrite(str(tmp / file), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
                raise OSError(f"{tmp / file}: could not be written")
        write_pfm(tmp / MIDDLEBURY_DISP_LEFT, np.where(np.isfinite(disp), disp, np.inf)
                  .astype(np.float32))
        write_calib_txt(tmp / CALIB, calib)
        try:
            os.rename(tmp, target)
        except OSError:  # another process wrote it first
            if not target.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def resolve_dataset(dataset: str) -> str:
    """``dataset`` itself, or for ``real:NAME`` the folder of :func:`real_pair_folder`."""
    if is_real_pair(dataset):
        return str(real_pair_folder(dataset[len(PREFIX):]))
    return dataset
