"""Render cache: hits return identical arrays; corrupt or partial entries are re-rendered."""

import numpy as np
import pytest

import scenes
from sim import render
from sim.cache import RenderCache, cache_key, default_cache_dir, resolve_cache
from sim.render import frames
from sim.rig import Rig


@pytest.fixture(scope="module")
def small_rig():
    return Rig.default(scale=0.25)


@pytest.fixture(scope="module")
def wall_scene():
    return scenes.load_scene("wall")


@pytest.fixture(scope="module")
def stripes(small_rig):
    p = small_rig.projector
    row = ((np.arange(p.width) // 4) % 2).astype(np.float32)
    return np.stack([np.tile(row, (p.height, 1)), np.tile(1 - row, (p.height, 1))])


def _arrays():
    rng = np.random.default_rng(0)
    return {"a": rng.random((30, 40)).astype(np.float32), "b": np.arange(10, dtype=np.int16),
            "m": rng.random((5, 5)) > 0.5}


def test_put_get_round_trip(tmp_path):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 1})
    assert cache.get(key) is None
    cache.put(key, _arrays())
    got = cache.get(key)
    for k, v in _arrays().items():
        assert got[k].dtype == v.dtype and got[k].shape == v.shape
        np.testing.assert_array_equal(got[k], v)
    assert not list(tmp_path.rglob("*.tmp"))  # atomic write leaves no temp files


def _corruptions(path):
    data = path.read_bytes()
    yield "truncated", data[: len(data) // 2]
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    yield "flipped byte", bytes(flipped)
    yield "empty", b""


def test_corrupt_entries_are_misses_and_removed(tmp_path):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 2})
    path = cache.put(key, _arrays())
    for _name, data in _corruptions(path):
        path.write_bytes(data)
        assert cache.get(key) is None
        assert not path.exists()
        cache.put(key, _arrays())


def test_valid_zip_with_wrong_checksum_is_a_miss(tmp_path):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 3})
    path = cache.put(key, _arrays())
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["a"] = arrays["a"] + 1  # data changed, checksum kept
    np.savez(path, **arrays)
    assert cache.get(key) is None


def test_cache_key_depends_on_every_part():
    base = {"scene": "abc", "rig": {"f": 600.0}, "arr": np.zeros(3), "spp": 4}
    k0 = cache_key(base)
    assert cache_key(dict(base)) == k0
    for change in ({"scene": "abd"}, {"rig": {"f": 600.0000001}}, {"arr": np.ones(3)},
                   {"arr": np.zeros(3, np.float32)}, {"spp": 1}):
        assert cache_key({**base, **change}) != k0


def test_default_folder_and_resolve(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    assert resolve_cache(True).root == tmp_path / "c"
    assert resolve_cache(False) is None
    with pytest.raises(ValueError):
        resolve_cache(3)


def test_render_cache_hit_and_rerender_of_corrupt_entry(tmp_path, monkeypatch, small_rig,
                                                        wall_scene, stripes):
    calls = []
    real = frames._FrameRenderer.render

    def counting(self, *a, **k):
        calls.append(1)
        return real(self, *a, **k)

    monkeypatch.setattr(frames._FrameRenderer, "render", counting)
    first = render.render_clean(wall_scene, small_rig, stripes, cache=tmp_path)
    second = render.render_clean(wall_scene, small_rig, stripes, cache=tmp_path)
    assert len(calls) == 1
    for k, v in first.to_arrays().items():
        np.testing.assert_array_equal(second.to_arrays()[k], v)
    entries = list(tmp_path.rglob("*.npz"))
    assert len(entries) == 1
    entries[0].write_bytes(entries[0].read_bytes()[:1000])  # a partial write
    third = render.render_clean(wall_scene, small_rig, stripes, cache=tmp_path)
    assert len(calls) == 2
    np.testing.assert_array_equal(third.left, first.left)
    np.testing.assert_array_equal(third.gt_left.depth, first.gt_left.depth)
    # any change to what made the render is a new entry
    render.render_clean(wall_scene, small_rig, stripes * 0.5, cache=tmp_path)
    assert len(calls) == 3 and len(list(tmp_path.rglob("*.npz"))) == 2
