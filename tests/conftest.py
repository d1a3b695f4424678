"""Test-wide settings: renders go to a temporary cache, never the user's own."""

from __future__ import annotations

import os

import numpy as np
import pytest


@pytest.fixture(scope="session", autouse=True)
def _private_render_cache(tmp_path_factory):
    old = os.environ.get("ACTIVESTEREO_CACHE")
    os.environ["ACTIVESTEREO_CACHE"] = str(tmp_path_factory.mktemp("render-cache"))
    yield
    if old is None:
        os.environ.pop("ACTIVESTEREO_CACHE", None)
    else:
        os.environ["ACTIVESTEREO_CACHE"] = old


# Test files that compile the stereo kernels first, interleaved with those that compile the
# renderer's: with ``pytest -n 2 --dist loadfile`` (``./run.sh test``) the two workers then
# compile different kernels at the start of a cold run instead of the same ones twice, and
# each later finds the other's in numba's cache. Without xdist the order does not matter.
_FIRST_FILES = ("test_cache.py", "test_stereo_opencv.py", "test_render.py", "test_stereo_optim.py",
                "test_dataset.py", "test_stereo_registry.py", "test_reproduce.py",
                "test_stereo_local.py", "test_cli_render.py", "test_labs.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_FIRST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable within a file


def build_bars(*, width, height, stripe_px, phase):
    """Toy pattern family: one plane of alternating stripes, shifted by ``phase`` stripes."""
    from sim.patterns import StripeBits

    sequence = np.roll(np.array([0, 1], dtype=np.int64), -phase)
    return StripeBits(sequence[None].astype(np.uint8), sequence, {"phase": phase})


@pytest.fixture
def toy_family():
    """Registers a toy pattern family "toy-bars" (with a --phase option) for one test, and
    removes it afterwards."""
    from sim.patterns import FAMILIES, FamilyParameter, register_family

    family = register_family(
        "toy-bars", build_bars, description="alternating bars (test)", default_planes=1,
        parameters=(FamilyParameter("phase", 0, "bar phase in stripes (0)", minimum=0),))
    try:
        yield family
    finally:
        FAMILIES.pop("toy-bars", None)
