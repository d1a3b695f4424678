"""Stereo engines from outside the package, beside the registered ones (stereo.ENGINES).

An engine is named by a string (``match --engine``, a bench suite, a sweep point):

- a registered name (``bm``, ``sgm``, ``spacetime``, ...);
- ``module:function``: ``function(left, right, max_disp, **options)`` with ``left`` /
  ``right`` float32 (T, H, W) stacks in [0, 1] (T = the point's ``wt``, 1 for two-frame
  algorithms), ``max_disp`` (int, disparities 0..max_disp-1 are searched) and, of the
  keyword options ``window``, ``cost``, ``lr_check``, ``lr_tolerance``, ``subpixel`` and the
  user's own, only those its signature names (all of them if it takes ``**kwargs``). It
  returns the left view's disparity, (H, W), px, NaN (or inf) where it has none. The module
  is imported from ``sys.path`` with the current folder first;
- ``cmd:TEMPLATE``: a command run once per map, the way Middlebury's evaluation runs
  algorithms. TEMPLATE is split like a shell line and each word formatted with ``{left}`` /
  ``{right}`` (PNG files of the first frame), ``{left_dir}`` / ``{right_dir}`` (folders of
  ``0000.png``, ``0001.png``, ... holding every frame), ``{out}`` (also ``{out_pfm}``: the
  PFM the command must write; INF = no estimate), ``{max_disp}``, ``{calib}`` (a Middlebury
  ``calib.txt``, when one is known) and ``{frames}``. Images are 8-bit grey (16-bit for a
  16-bit sensor).
"""

from __future__ import annotations

import importlib
import inspect
import os
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["EngineHandle", "resolve_engine", "COMMAND_PREFIX"]

COMMAND_PREFIX = "cmd:"
PLACEHOLDERS = ("left", "right", "left_dir", "right_dir", "out", "out_pfm", "max_disp", "calib",
                "frames")
#: the point options an engine may take (experiments.harness.point passes them)
POINT_OPTIONS = ("window", "cost", "lr_check", "lr_tolerance", "subpixel")


@dataclass(frozen=True)
class EngineHandle:
    """An engine ready to run: ``run(left, right, *, max_disp, **options)`` -> float32 (H, W)
    disparity, NaN = invalid. ``spacetime``: True (matches every frame given), False (frame 0
    only) or None (external: takes whatever frames it is given). ``options``: the option names
    it accepts, or None for any."""

    name: str
    run: Callable[..., np.ndarray]
    spacetime: bool | None
    options: tuple[str, ...] | None
    description: str = ""


def resolve_engine(spec: str, *, calib: dict | None = None, timeout_s: float | None = None
                   ) -> EngineHandle:
    """The :class:`EngineHandle` named by ``spec`` (see the module docstring). ``calib``: the
    Middlebury calib dict a command's ``{calib}`` gets. ValueError with one line for a name
    that resolves to nothing."""
    import stereo

    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"engine: expected a name, module:function or cmd:COMMAND, got "
                         f"{spec!r}")
    from experiments.harness.decode import DECODE_ENGINES

    if spec in DECODE_ENGINES:
        def decoder(left, right, *, max_disp, **options):
            raise ValueError(f"{spec} decodes a whole capture, not a stack of frames: run it "
                             "as the engine of a point, or activestereo decode DATASET")

        return EngineHandle(spec, decoder, False, ("white_threshold", "black_threshold"),
                            DECODE_ENGINES[spec])
    if spec in stereo.ENGINES:
        engine = stereo.ENGINES[spec]

        def run(left, right, *, max_disp, **options):
            return stereo.run_engine(spec, left, right, max_disp=max_disp, **options)

        return EngineHandle(spec, run, engine.spacetime, engine.options, engine.description)
    if spec.startswith(COMMAND_PREFIX):
        return _command_engine(spec, spec[len(COMMAND_PREFIX):], calib, timeout_s)
    if ":" in spec:
        return _function_engine(spec)
    raise ValueError(f"engine: unknown engine {spec!r}; pass one of {', '.join(stereo.ENGINES)}, "
                     "module:function or cmd:COMMAND")


def _as_disparity(name: str, disp, shape: tuple[int, int]) -> np.ndarray:
    arr = np.asarray(disp)
    if arr.shape != shape or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"engine {name!r} returned {arr.dtype} {arr.shape}; expected a "
                         f"disparity map of shape {shape} (H, W)")
    out = arr.astype(np.float32)
    out[~np.isfinite(out)] = np.nan
    return out


def _stack(img) -> np.ndarray:
    a = np.asarray(img, dtype=np.float32)
    return a[None] if a.ndim == 2 else a


def _function_engine(spec: str) -> EngineHandle:
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr or not all(p.isidentifier() for p in module_name.split(".")) \
            or not all(p.isidentifier() for p in attr.split(".")):
        raise ValueError(f"engine: {spec!r} is not module:function (for example "
                         "mypackage.stereo:match)")
    cwd = os.getcwd()
    added = cwd not in sys.path
    if added:
        sys.path.insert(0, cwd)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"engine: cannot import {module_name!r} for {spec!r}: {exc}; put it on "
                         "PYTHONPATH or in the current folder") from None
    finally:
        if added:
            sys.path.remove(cwd)
    fn = module
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise ValueError(f"engine: module {module_name!r} has no {attr!r}")
    if not callable(fn):
        raise ValueError(f"engine: {spec!r} is not callable")
    params = inspect.signature(fn).parameters
    takes_any = any(v.kind == v.VAR_KEYWORD for v in params.values())
    names = tuple(n for n in params if n not in ("left", "right", "max_disp"))

    def run(left, right, *, max_disp, **options):
        left, right = _stack(left), _stack(right)
        kept = {k: v for k, v in options.items()
                if takes_any or k in params or k not in POINT_OPTIONS}
        return _as_disparity(spec, fn(left, right, max_disp, **kept), left.shape[1:])

    return EngineHandle(spec, run, None, None if takes_any else names,
                        (inspect.getdoc(fn) or "").split("\n")[0])


def _write_frames(folder: Path, stack: np.ndarray) -> None:
    """Write the float32 (T, H, W) stack in [0, 1] as 8-bit grey ``0000.png``, ... files."""
    from sim.io import write_png

    folder.mkdir()
    for f, img in enumerate(stack):
        write_png(folder / f"{f:04d}.png", np.clip(np.rint(img * 255), 0, 255).astype(np.uint8))


def _command_engine(spec: str, template: str, calib: dict | None,
                    timeout_s: float | None) -> EngineHandle:
    try:
        words = shlex.split(template)
    except ValueError as exc:
        raise ValueError(f"engine command {template!r}: {exc}") from None
    if not words:
        raise ValueError("engine: cmd: needs a command, e.g. cmd:prog {left} {right} {out}")
    for word in words:
        try:
            word.format(**{k: "" for k in PLACEHOLDERS})
        except (KeyError, IndexError, ValueError) as exc:
            raise ValueError(f"engine command {template!r}: unknown placeholder {exc}; use "
                             f"{', '.join('{' + p + '}' for p in PLACEHOLDERS)}") from None
    if not any("{out}" in w or "{out_pfm}" in w for w in words):
        raise ValueError(f"engine command {template!r} has no {{out}}: it must write the "
                         "disparity PFM there")

    def run(left, right, *, max_disp, **_options):
        from sim.dataset.names import CALIB, LEFT_FRAMES, RIGHT_FRAMES
        from sim.io import read_pfm, write_calib_txt

        left, right = _stack(left), _stack(right)
        with tempfile.TemporaryDirectory(prefix="activestereo-engine-") as tmp:
            root = Path(tmp)
            left_dir, right_dir = root / LEFT_FRAMES, root / RIGHT_FRAMES
            _write_frames(left_dir, left)
            _write_frames(right_dir, right)
            out = root / "estimate.pfm"
            values = {"left": left_dir / "0000.png", "right": right_dir / "0000.png",
                      "left_dir": left_dir, "right_dir": right_dir, "out": out,
                      "out_pfm": out, "max_disp": int(max_disp), "frames": len(left),
                      "calib": root / CALIB if calib is not None else ""}
            if calib is not None:
                write_calib_txt(root / CALIB, calib)
            argv = [w.format(**{k: str(v) for k, v in values.items()}) for w in words]
            try:
                done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s,
                                      check=False)
            except FileNotFoundError:
                raise ValueError(f"engine command: {argv[0]!r} not found; pass a program on "
                                 "PATH or its path") from None
            except subprocess.TimeoutExpired:
                raise ValueError(f"engine command {argv[0]!r} ran past {timeout_s:g} s") from None
            if done.returncode != 0:
                last = (done.stderr.strip().splitlines() or ["(no output)"])[-1][:200]
                raise ValueError(f"engine command {argv[0]!r} exited with status "
                                 f"{done.returncode}: {last}")
            if not out.is_file():
                raise ValueError(f"engine command {argv[0]!r} wrote no {{out}} PFM")
            disp = read_pfm(out)
        return _as_disparity(spec, disp, left.shape[1:])

    return EngineHandle(spec, run, None, None, f"external command {words[0]}")
