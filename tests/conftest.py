"""Test-wide settings: renders go to a temporary cache, never the user's own."""

from __future__ import annotations

import os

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
