"""Pseudo-random dot patterns, the kind an active-stereo depth camera's infrared projector casts
(Intel RealSense D4xx class): an *approximation* of such a projector, not any vendor's
pattern.

``dots``: ``n_dots`` (default 8000 at 1024 x 768, scaled with the area) disks of ``dot_px``
(3 at 1024 px wide) projector px diameter at seeded positions with at least ``spacing_px`` (5
at 1024 px wide) between centres (Poisson-disc sampling by dart throwing, which fills up near
0.55 of the plane with disks of that diameter; 0: independent positions), on a black image;
``n_planes`` images, each with its own dots (a moving dot pattern, as some sensors cast).
``speckle_looks`` > 0 multiplies each image by a seeded gamma-distributed field of mean 1
and shape ``speckle_looks`` per projector pixel (the approximation SimSense makes of laser
speckle; fewer looks, more speckle), clipped to 1.
Pixels whose centre lies within a dot's radius are lit (1), the others dark (0).
"""

from __future__ import annotations

import numpy as np

from sim.patterns.families import FamilyParameter, register_family
from sim.patterns.sets import PatternSet, _check_image_size, _freeze

__all__ = ["dot_centres"]

_MAX_TRIES = 30  # dart-throwing candidates per accepted dot before giving up


def dot_centres(n_dots: int, width: int, height: int, spacing_px: float,
                rng: np.random.Generator) -> np.ndarray:
    """float64 (N, 2) (x, y) dot centres in projector px (pixel centres at integers), at least
    ``spacing_px`` apart; ValueError when ``n_dots`` of them do not fit."""
    if spacing_px <= 0:
        return np.stack([rng.uniform(-0.5, width - 0.5, n_dots),
                         rng.uniform(-0.5, height - 0.5, n_dots)], -1)
    cell = spacing_px / np.sqrt(2)  # one centre per grid cell at most
    gw, gh = int(np.ceil(width / cell)), int(np.ceil(height / cell))
    grid = np.full((gh, gw), -1, np.int64)
    out = np.empty((n_dots, 2))
    n, tries = 0, 0
    batch = 4096
    while n < n_dots:
        if tries > _MAX_TRIES * n_dots:
            raise ValueError(f"{n_dots} dots {spacing_px:g} px apart do not fit a {width}x"
                             f"{height} projector (placed {n}); pass fewer dots (n_dots) or a "
                             "smaller spacing_px")
        cand = np.stack([rng.uniform(-0.5, width - 0.5, batch),
                         rng.uniform(-0.5, height - 0.5, batch)], -1)
        tries += batch
        for x, y in cand:
            gx, gy = int((x + 0.5) / cell), int((y + 0.5) / cell)
            ok = True
            for yy in range(max(gy - 2, 0), min(gy + 3, gh)):
                for xx in range(max(gx - 2, 0), min(gx + 3, gw)):
                    j = grid[yy, xx]
                    if j >= 0 and (out[j, 0] - x) ** 2 + (out[j, 1] - y) ** 2 < spacing_px ** 2:
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                grid[gy, gx] = n
                out[n] = x, y
                n += 1
                if n == n_dots:
                    break
    return out


def _disks(centres: np.ndarray, dot_px: int, width: int, height: int) -> np.ndarray:
    """float32 (H, W): 1 where a pixel centre lies within dot_px / 2 of a centre."""
    image = np.zeros((height, width), np.float32)
    r = dot_px / 2
    reach = int(np.ceil(r))
    offsets = [(dx, dy) for dy in range(-reach, reach + 1) for dx in range(-reach, reach + 1)]
    cx, cy = np.rint(centres[:, 0]).astype(int), np.rint(centres[:, 1]).astype(int)
    for dx, dy in offsets:
        x, y = cx + dx, cy + dy
        inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
        near = (x - centres[:, 0]) ** 2 + (y - centres[:, 1]) ** 2 <= r * r
        keep = inside & near
        image[y[keep], x[keep]] = 1.0
    return image


#: the defaults at a 1024 x 768 projector; other sizes scale them (the count with the area, the
#: sizes with the width), so that a scaled rig sees the same pattern
DEFAULT_DOTS, DEFAULT_DOT_PX, DEFAULT_SPACING_PX = 8000, 3, 5


def _build_dots(*, width: int, height: int, stripe_px: int, seed: int, n_dots: int | None,
                dot_px: int | None, spacing_px: int | None, n_planes: int,
                speckle_looks: int) -> PatternSet:
    _check_image_size(n_planes, height, width)
    given = {"n_dots": n_dots, "dot_px": dot_px, "spacing_px": spacing_px}
    if n_dots is None:
        n_dots = max(1, round(DEFAULT_DOTS * width * height / (1024 * 768)))
    if dot_px is None:
        dot_px = max(1, round(DEFAULT_DOT_PX * width / 1024))
    if spacing_px is None:
        spacing_px = round(DEFAULT_SPACING_PX * width / 1024)
    rng = np.random.default_rng([int(seed), 0x0D075])
    images = np.empty((n_planes, height, width), np.float32)
    for t in range(n_planes):
        images[t] = _disks(dot_centres(n_dots, width, height, spacing_px, rng), dot_px, width,
                           height)
        if speckle_looks:
            field = rng.gamma(speckle_looks, 1.0 / speckle_looks, (height, width))
            images[t] = np.minimum(images[t] * field.astype(np.float32), 1.0)
    codewords = np.ascontiguousarray((images[:, 0, :] > 0.5).T.astype(np.uint8))
    params = {"family": "dots", "width": width, "height": height, "stripe_px": 1,
              "seed": int(seed), "n_dots": int(n_dots), "dot_px": int(dot_px),
              "spacing_px": int(spacing_px), "n_planes": int(n_planes),
              "speckle_looks": int(speckle_looks),
              "fill": float(images.mean()),
              "note": "an approximation of a depth camera's dot projector, not a vendor's "
                      "pattern",
              "codewords": "row 0 of each image, > 0.5"}
    parameters = {"width": width, "height": height, "stripe_px": stripe_px, "seed": int(seed),
                  **given, "n_planes": n_planes, "speckle_looks": speckle_looks}
    return PatternSet(family="dots", images=_freeze(images), stripe_px=1,
                      codewords=_freeze(codewords), sequence=None, params=params,
                      parameters=parameters)


register_family(
    "dots", _build_dots, kind="image", label="DOTS", default_planes=1,
    description="seeded pseudo-random dots (a depth camera's dot projector, approximated): "
                "Poisson-disc spacing, optional gamma speckle",
    parameters=(FamilyParameter("seed", 0, "seed of the dots (0)", minimum=0),
                FamilyParameter("n_dots", None, "dots per image (8000 at 1024 x 768, scaled "
                                "with the area)", maximum=1 << 22),
                FamilyParameter("dot_px", None, "dot diameter in projector px (3 at 1024 px "
                                "wide, scaled)", maximum=256),
                FamilyParameter("spacing_px", None, "least distance between dot centres, "
                                "projector px; 0 = independent positions (5 at 1024 px wide, "
                                "scaled)", minimum=0, maximum=1 << 12),
                FamilyParameter("n_planes", 1, "dot images, each with its own dots (1)",
                                cli_flag="--planes"),
                FamilyParameter("speckle_looks", 0, "gamma speckle of this many looks; 0 = "
                                "none (0)", minimum=0, maximum=1000)))
