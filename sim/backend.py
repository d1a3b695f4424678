"""Choose and set up the Mitsuba variant: CUDA where a GPU works, else LLVM, else scalar.

Order: ``$ACTIVESTEREO_VARIANT`` (forces a variant), ``cuda_ad_mono`` when drjit finds a
working CUDA device, ``llvm_ad_mono`` when a libLLVM that drjit accepts (16-20; 14 is too old
and 15 aborts the process) is found, else ``scalar_rgb`` with a one-line notice on stderr.
``DRJIT_LIBLLVM_PATH`` is set automatically before drjit is imported (a value the user set is
kept). Only this module and the render package (:mod:`sim.render.mitsuba_scene`,
:mod:`sim.render.tuning`) import mitsuba or drjit.
"""

from __future__ import annotations

import glob
import os
import re
import sys

__all__ = ["ENV_VARIANT", "find_libllvm", "variant", "mitsuba", "reset"]

ENV_VARIANT = "ACTIVESTEREO_VARIANT"
ACCEPTED_LLVM = (19, 18, 20, 17, 16)  # preference order; 14 is refused, 15 aborts

_LIB_DIRS = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/opt/homebrew/opt/llvm/lib",
    "/usr/local/opt/llvm/lib",
)

_state: dict = {}


def _llvm_version(path: str) -> int | None:
    name = os.path.basename(path)
    m = re.match(r"libLLVM(?:-|\.so\.|\.)(\d+)", name)
    if m is None:
        m = re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else None


def find_libllvm() -> str | None:
    """Path of a libLLVM that drjit accepts (major version 16-20, 19 preferred), or None.

    Searches the multiarch library folders and ``/usr/lib/llvm-N/lib``; never returns
    LLVM 14 (refused by drjit) or 15 (aborts the process).
    """
    candidates: dict[int, list[str]] = {}
    patterns = []
    for d in _LIB_DIRS:
        patterns += [f"{d}/libLLVM.so.*", f"{d}/libLLVM-*.so*", f"{d}/libLLVM.*.dylib",
                     f"{d}/libLLVM.dylib"]
    patterns += ["/usr/lib/llvm-*/lib/libLLVM*.so*"]
    for pat in patterns:
        for path in sorted(glob.glob(pat)):
            v = _llvm_version(path)
            if v in ACCEPTED_LLVM and os.path.isfile(path):
                candidates.setdefault(v, []).append(path)
    for v in ACCEPTED_LLVM:
        if v in candidates:
            # the most specific name (libLLVM.so.19.1) before symlink aliases
            return sorted(candidates[v], key=lambda p: (-len(os.path.basename(p)), p))[0]
    return None


def _notice(msg: str) -> None:
    print(f"activestereo: {msg}", file=sys.stderr)


def _choose(mi) -> str:
    import drjit as dr

    forced = os.environ.get(ENV_VARIANT, "").strip()
    available = mi.variants()
    if forced:
        usable = [v for v in available if v.endswith(("_mono", "_rgb"))]
        if forced not in usable:
            raise ValueError(f"{ENV_VARIANT}={forced!r} is not a usable mitsuba variant of this "
                             f"build; pass one of {', '.join(usable)}")
        return forced
    if "cuda_ad_mono" in available and dr.has_backend(dr.JitBackend.CUDA):
        return "cuda_ad_mono"
    if "llvm_ad_mono" in available and dr.has_backend(dr.JitBackend.LLVM):
        return "llvm_ad_mono"
    fallback = "scalar_mono" if "scalar_mono" in available else "scalar_rgb"
    _notice(f"no CUDA GPU and no usable libLLVM (16-20) found: rendering with mitsuba's slow "
            f"{fallback} variant (as root: apt-get install libllvm19).")
    return fallback


def mitsuba():
    """Import mitsuba, select the variant (once per process) and return the module."""
    if "mi" not in _state:
        if not os.environ.get("DRJIT_LIBLLVM_PATH"):
            lib = find_libllvm()
            if lib is not None:
                os.environ["DRJIT_LIBLLVM_PATH"] = lib
        import mitsuba as mi

        chosen = _choose(mi)
        _state["mi"], _state["variant"] = mi, chosen
    mi = _state["mi"]
    if mi.variant() != _state["variant"]:
        mi.set_variant(_state["variant"])
    return mi


def variant() -> str:
    """Name of the mitsuba variant renders use (selects it on first call)."""
    mitsuba()
    return _state["variant"]


def reset() -> None:
    """Forget the chosen variant so the next :func:`mitsuba` call chooses again (tests)."""
    _state.pop("variant", None)
    if "mi" in _state:
        _state["variant"] = _choose(_state["mi"])
