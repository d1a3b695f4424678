"""Pattern images from files: ``file:PATH`` wherever a pattern family is named (``render
--pattern``, the ``pattern`` of sweep and bench points). PATH is an 8- or 16-bit grey PNG (one
pattern), a folder of them (one pattern each, in name order) or a NumPy ``.npy`` array of
shape (H, W) or (T, H, W) (integers as 8- or 16-bit values, floats in [0, 1]). Pattern values
are what is sent to the projector, 1 = full brightness (``Projector.response`` then applies);
images of another size than the projector's are refused, or resampled with ``resample``
(binary images nearest-neighbour, so a code stays binary; grey ones by area when shrinking,
bilinear when enlarging), the set then recording ``resampled_from`` and ``resample``.

The set records itself (``PatternSet.to_dict``) with the file's name, the sha256 of its bytes
and of the images; ``PatternSet.from_dict`` reads the file again and refuses one whose images
changed.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from sim.patterns.sets import PatternSet, _check_image_size, _freeze

__all__ = ["FILE_PREFIX", "FILE_FAMILY", "is_pattern_file", "pattern_file_path",
           "pattern_files", "pattern_file_set", "pattern_file_sha256",
           "pattern_file_from_record", "resample_images"]

#: the prefix of a pattern named by a file, and the ``PatternSet.family`` of such a set
FILE_PREFIX = "file:"
FILE_FAMILY = "file"


def is_pattern_file(name) -> bool:
    """True for a ``file:PATH`` pattern name."""
    return isinstance(name, str) and name.startswith(FILE_PREFIX)


def pattern_file_path(name: str) -> Path:
    """The path of a ``file:PATH`` name (ValueError for an empty one)."""
    path = name[len(FILE_PREFIX):] if is_pattern_file(name) else name
    if not path:
        raise ValueError("pattern file:PATH needs a path, e.g. file:dots.png (a PNG, a folder "
                         "of PNGs or a .npy stack)")
    return Path(path)


def pattern_files(path: Path) -> list[Path]:
    """The files a pattern path names: itself, or a folder's PNGs in name order; ValueError
    for a missing path or a folder without PNGs."""
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() == ".png")
        if not files:
            raise ValueError(f"pattern folder {path}: no .png file in it; put one PNG per "
                             "pattern there")
        return files
    if not path.is_file():
        raise ValueError(f"pattern file {path}: no such file or folder; pass a PNG, a folder of "
                         "PNGs or a .npy stack")
    return [path]


def pattern_file_sha256(path: str | Path) -> str:
    """sha256 of the names and bytes of the file (or the folder's PNGs) a pattern names."""
    digest = hashlib.sha256()
    for f in pattern_files(Path(path)):
        digest.update(f.name.encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()


def _png_values(path: Path) -> np.ndarray:
    import cv2

    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise ValueError(f"pattern file {path}: not a readable image; pass an 8- or 16-bit grey "
                         "PNG")
    if arr.ndim != 2:
        raise ValueError(f"pattern file {path}: has {arr.shape[2]} channels; pass a grey PNG "
                         "(one channel: the projector's value per pixel)")
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / np.float32(255)
    if arr.dtype == np.uint16:
        return arr.astype(np.float32) / np.float32(65535)
    raise ValueError(f"pattern file {path}: {arr.dtype} pixels; pass an 8- or 16-bit PNG")


def _npy_values(path: Path) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ValueError(f"pattern file {path}: not a NumPy .npy array ({exc}); pass one of "
                         "shape (H, W) or (T, H, W)") from None
    if arr.ndim not in (2, 3) or 0 in arr.shape:
        raise ValueError(f"pattern file {path}: shape {arr.shape}; pass (H, W) or (T, H, W)")
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / np.float32(255)
    if arr.dtype == np.uint16:
        return arr.astype(np.float32) / np.float32(65535)
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"pattern file {path}: {arr.dtype} values; pass uint8, uint16 or floats "
                         "in [0, 1]")
    values = arr.astype(np.float32)
    if not np.isfinite(values).all():
        raise ValueError(f"pattern file {path}: holds NaN or inf; pass finite values in [0, 1]")
    if values.min() < 0 or values.max() > 1:
        raise ValueError(f"pattern file {path}: values {values.min():g}..{values.max():g}; pass "
                         "values in [0, 1] (1 = full brightness)")
    return values


def resample_images(values: np.ndarray, width: int, height: int) -> tuple[np.ndarray, str]:
    """(float32 (T, height, width) images, the method's name) of float (T, H, W) ``values``
    in [0, 1]: binary images nearest-neighbour ("nearest"), grey ones by pixel area when
    shrinking ("area"), bilinear otherwise ("bilinear"); clipped to [0, 1]."""
    import cv2

    binary = bool(np.all((values == 0) | (values == 1)))
    h, w = values.shape[1:]
    if binary:
        method, flag = "nearest", cv2.INTER_NEAREST
    elif width <= w and height <= h:
        method, flag = "area", cv2.INTER_AREA
    else:
        method, flag = "bilinear", cv2.INTER_LINEAR
    out = np.stack([cv2.resize(np.ascontiguousarray(v, np.float32), (width, height),
                               interpolation=flag) for v in values])
    return np.clip(out, 0.0, 1.0), method


def pattern_file_set(name: str, *, width: int, height: int,
                     resample: bool = False) -> PatternSet:
    """The PatternSet of the pattern file ``name`` (``file:PATH`` or PATH) for a ``width`` x
    ``height`` projector; ValueError (one line naming the file) for a missing or unreadable
    file, a colour image, NaN, values outside [0, 1] or (without ``resample``, which
    resamples them: :func:`resample_images`) images of another size."""
    path = pattern_file_path(name)
    files = pattern_files(path)
    if len(files) == 1 and files[0].suffix.lower() == ".npy":
        values = _npy_values(files[0])
    elif any(f.suffix.lower() != ".png" for f in files):
        raise ValueError(f"pattern file {path}: pass a .png, a folder of them or a .npy stack")
    else:
        images = [_png_values(f) for f in files]
        shapes = {im.shape for im in images}
        if len(shapes) != 1:
            raise ValueError(f"pattern folder {path}: images of sizes {sorted(shapes)}; pass "
                             "PNGs of one size")
        values = np.stack(images)
    values = values[None] if values.ndim == 2 else values
    resampled = {}
    if values.shape[1:] != (height, width):
        if not resample:
            raise ValueError(f"pattern file {path}: images are {values.shape[2]}x"
                             f"{values.shape[1]} px but the projector is {width}x{height}; "
                             "pass images of its size, or have them resampled (render "
                             "--resample-pattern; a point's pattern_options {resample: true})")
        _check_image_size(values.shape[0], height, width)
        resampled = {"resampled_from": [int(values.shape[2]), int(values.shape[1])]}
        values, resampled["resample"] = resample_images(values, width, height)
    _check_image_size(values.shape[0], height, width)
    images = _freeze(np.ascontiguousarray(values, np.float32))
    codewords = _freeze(np.ascontiguousarray((images[:, 0, :] > 0.5).T.astype(np.uint8)))
    params = {"family": FILE_FAMILY, "width": width, "height": height, "stripe_px": 1,
              "source": str(path.resolve()), "files": [f.name for f in files],
              "file_sha256": pattern_file_sha256(path), "n_planes": int(images.shape[0]),
              "codewords": "row 0 of each image, > 0.5", **resampled}
    parameters = {"path": str(path), "width": width, "height": height,
                  **({"resample": True} if resampled else {})}
    return PatternSet(family=FILE_FAMILY, images=images, stripe_px=1, codewords=codewords,
                      sequence=None, params=params, parameters=parameters)


def pattern_file_from_record(record) -> PatternSet:
    """The set a file set's ``PatternSet.to_dict`` record describes, read from its file again;
    ValueError when the record lacks path, width or height, or the file now holds other
    images than its ``sha256`` says."""
    parameters = record["parameters"]
    try:
        rebuilt = pattern_file_set(str(parameters["path"]), width=int(parameters["width"]),
                                   height=int(parameters["height"]),
                                   resample=bool(parameters.get("resample", False)))
    except KeyError as exc:
        raise ValueError(f"a file pattern record needs parameters path, width and height; "
                         f"{exc} is missing") from None
    if "sha256" in record and record["sha256"] != rebuilt.sha256:
        raise ValueError(f"pattern file {parameters['path']} now holds other images (sha256 "
                         f"{rebuilt.sha256[:12]}..., the record says "
                         f"{str(record['sha256'])[:12]}...); pass the file the record was made "
                         "from")
    return rebuilt
