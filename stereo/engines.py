"""Engine registry for the command line and the harness (conventions: docs/rig.md).

:data:`ENGINES` maps each engine's name to its :class:`Engine` record; a new engine is one
:func:`register_engine` call. ``run_engine(name, left, right, max_disp=..., **options)``
returns float32 (H, W) left disparity, NaN = invalid. ``left`` / ``right`` are float32 (H, W)
images or (T, H, W) stacks; spatial engines match frame 0 of a stack, space-time engines
(``ENGINES[name].spacetime``) use every frame (or the first wt of a (wx, wy, wt) window).
Options are the keyword arguments of the engine's function; the OpenCV engines take
``window=(b, b)`` for their block size and ``lr_check`` / ``lr_tolerance`` for
disp12MaxDiff, like the others.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .depth_camera import depth_camera_match
from .dp import scanline_dp
from .local import block_match, spacetime_match
from .opencv import opencv_bm, opencv_sgbm
from .semiglobal import sgm

__all__ = ["Engine", "ENGINES", "register_engine", "run_engine", "options_of", "describe"]

_IMAGE_ARGS = ("left", "right", "max_disp")


@dataclass(frozen=True)
class Engine:
    """One stereo engine of the registry.

    run(left, right, *, max_disp, **options): float32 (H, W) left disparity, NaN = invalid.
    function: the function whose keyword arguments (less left, right, max_disp) are the
    engine's options; extra_options: the options ``run`` takes on top of them.
    spacetime: the engine matches every frame of (T, H, W) stacks (else frame 0 only).
    """

    name: str
    run: Callable[..., np.ndarray]
    function: Callable
    description: str
    spacetime: bool = False
    extra_options: tuple[str, ...] = ()

    @property
    def options(self) -> tuple[str, ...]:
        """The option names the engine accepts: its function's, then extra_options."""
        params = inspect.signature(self.function).parameters
        names = [p for p, v in params.items()
                 if p not in _IMAGE_ARGS and v.kind != v.VAR_KEYWORD]
        return tuple(names) + tuple(self.extra_options)


ENGINES: dict[str, Engine] = {}


def register_engine(name: str, run: Callable[..., np.ndarray], description: str, *,
                    function: Callable | None = None, spacetime: bool = False,
                    extra_options=(), replace: bool = False) -> Engine:
    """Add engine ``name`` to :data:`ENGINES` and return its :class:`Engine`.

    ``run(left, right, *, max_disp, **options)`` computes it; ``function`` (default ``run``)
    names its options (see :class:`Engine`). Raises ValueError if ``name`` is taken, unless
    ``replace``.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"engine name must be a non-empty string, got {name!r}")
    if name in ENGINES and not replace:
        raise ValueError(f"engine {name!r} is already registered; pass replace=True to "
                         "replace it")
    engine = Engine(name, run, run if function is None else function, description,
                    bool(spacetime), tuple(extra_options))
    ENGINES[name] = engine
    return engine


def _frame0(img):
    return img[0] if isinstance(img, np.ndarray) and img.ndim == 3 else img


def _opencv_options(name, options):
    opts = dict(options)
    window = opts.pop("window", None)
    if window is not None:
        if (not isinstance(window, (tuple, list)) or len(window) != 2
                or window[0] != window[1]):
            raise ValueError(f"{name}: OpenCV blocks are square; pass window=(b, b), got "
                             f"{window!r}")
        if "block_size" in opts:
            raise ValueError(f"{name}: pass window or block_size, not both")
        opts["block_size"] = window[0]
    cost = opts.pop("cost", "sad")
    if cost != "sad":
        raise ValueError(f"{name}: OpenCV's cost is fixed (SAD / Birchfield-Tomasi); drop "
                         f"cost={cost!r}")
    if opts.pop("subpixel", True) is not True:
        raise ValueError(f"{name}: OpenCV always refines to 1/16 px; drop subpixel")
    lr = opts.pop("lr_check", True)
    tol = opts.pop("lr_tolerance", 1)
    opts["lr_tolerance"] = tol if lr else None
    return opts


def _bm(left, right, *, max_disp, **options):
    return block_match(_frame0(left), _frame0(right), max_disp, **options)


def _spacetime(left, right, *, max_disp, **options):
    return spacetime_match(left, right, max_disp, **options)


def _sgm(left, right, *, max_disp, **options):
    return sgm(_frame0(left), _frame0(right), max_disp, **options)


def _spacetime_sgm(left, right, *, max_disp, **options):
    return sgm(left, right, max_disp, **options)


def _dp(left, right, *, max_disp, **options):
    return scanline_dp(_frame0(left), _frame0(right), max_disp, **options)


def _opencv_bm(left, right, *, max_disp, **options):
    return opencv_bm(_frame0(left), _frame0(right), max_disp,
                     **_opencv_options("opencv-bm", options))


def _opencv_sgbm(left, right, *, max_disp, **options):
    return opencv_sgbm(_frame0(left), _frame0(right), max_disp,
                       **_opencv_options("opencv-sgbm", options))


register_engine("bm", _bm, "window stereo, winner-take-all (SAD/SSD/ZNCC/census), L/R check, "
                "sub-pixel; frame 0", function=block_match)
register_engine("spacetime", _spacetime, "space-time stereo: (wx, wy, wt) windows over the "
                "first wt frames", function=spacetime_match, spacetime=True)
register_engine("sgm", _sgm, "semi-global matching (4, 5 or 8 paths, P1/P2) over window costs; "
                "frame 0", function=sgm)
register_engine("spacetime-sgm", _spacetime_sgm, "semi-global matching over space-time window "
                "costs (all frames)", function=sgm, spacetime=True)
register_engine("dp", _dp, "scanline dynamic programming (Potts or truncated L1); frame 0",
                function=scanline_dp)


def _depth_camera(left, right, *, max_disp, cost="census", lr_check=True, **options):
    if cost != "census":
        raise ValueError(f"depth-camera: the chain's cost is census; drop cost={cost!r} or "
                         "pass cost census")
    if lr_check is not True:
        raise ValueError("depth-camera: the chain always checks left against right; drop "
                         "lr_check, or use engine sgm with cost census")
    return depth_camera_match(_frame0(left), _frame0(right), max_disp, **options)


register_engine("depth-camera", _depth_camera, "a depth camera's chain (RealSense D4xx class): "
                "census 7x7, 4-path SGM, L/R check, sub-pixel, 3x3 median; frame 0",
                function=depth_camera_match, extra_options=("cost", "lr_check"))
# what _opencv_options translates for OpenCV
_OPENCV_EXTRA = ("cost", "lr_check", "subpixel", "window")
register_engine("opencv-bm", _opencv_bm, "cv2.StereoBM baseline (NaN where OpenCV marks "
                "invalid); frame 0", function=opencv_bm, extra_options=_OPENCV_EXTRA)
register_engine("opencv-sgbm", _opencv_sgbm, "cv2.StereoSGBM baseline (MODE_SGBM by default); "
                "frame 0", function=opencv_sgbm, extra_options=_OPENCV_EXTRA)


def _engine(name) -> Engine:
    engine = ENGINES.get(name) if isinstance(name, str) else None
    if engine is None:
        raise ValueError(f"unknown engine {name!r}; choose one of {', '.join(ENGINES)}")
    return engine


def options_of(name: str) -> tuple[str, ...]:
    """The option names engine ``name`` accepts (ValueError listing the engines if unknown)."""
    return _engine(name).options


def run_engine(name, left, right, *, max_disp, **options) -> np.ndarray:
    """Run engine ``name``; float32 (H, W) left disparity, NaN = invalid.

    Raises ValueError for an unknown engine or option (the message lists the choices).
    """
    engine = _engine(name)
    allowed = engine.options
    for key in options:
        if key not in allowed:
            raise ValueError(f"engine {name!r} has no option {key!r}; it takes "
                             f"{', '.join(allowed)}")
    return engine.run(left, right, max_disp=max_disp, **options)


def describe() -> dict[str, str]:
    """{engine name: one-line description}."""
    return {name: engine.description for name, engine in ENGINES.items()}

