"""Render cache: hits return identical arrays; damaged entries are removed and re-rendered; the
size cap evicts the least recently used; left-over temporaries are swept; an unusable folder
turns the cache off with one notice; ``activestereo cache info|clean``; ``--no-cache``."""

import errno
import hashlib
import io
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import scenes
from experiments.cli import main
from sim import cache as cache_module
from sim import render
from sim.cache import RenderCache, cache_key, default_cache_dir, default_max_bytes, resolve_cache
from sim.geometry import Rig
from sim.render import renderer


@pytest.fixture(autouse=True)
def _fresh_process_state(monkeypatch):
    """Each test starts as a fresh process would: no notice given, no folder marked."""
    for name in ("_reported", "_unreadable", "_unwritable"):
        monkeypatch.setattr(cache_module, name, set())
    monkeypatch.setattr(cache_module, "_opened", {})
    monkeypatch.setattr(cache_module, "_mine", {})
    monkeypatch.delenv("ACTIVESTEREO_CACHE_MAX_GB", raising=False)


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


def _arrays(seed=0):
    rng = np.random.default_rng(seed)
    return {"a": rng.random((30, 40)).astype(np.float32), "b": np.arange(10, dtype=np.int16),
            "m": rng.random((5, 5)) > 0.5, "nan": np.array([np.nan, np.inf, -0.0], np.float32)}


def _assert_same(got, want):
    assert sorted(got) == sorted(want)
    for k, v in want.items():
        assert got[k].dtype == v.dtype and got[k].shape == v.shape, k
        assert got[k].tobytes() == v.tobytes(), k


def test_put_get_round_trip(tmp_path):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 1})
    assert cache.get(key) is None
    path = cache.put(key, _arrays())
    assert path == tmp_path / key[:2] / f"{key}.v2.entry" and key in cache
    _assert_same(cache.get(key), _arrays())
    assert not list(tmp_path.rglob("*.tmp"))  # atomic write leaves no temp files


def test_reserved_names_are_refused(tmp_path):
    for name in ("__key__", "__checksum__"):
        with pytest.raises(ValueError, match="reserved"):
            RenderCache(tmp_path).put(cache_key({"x": 0}), {name: np.zeros(1)})


def _corruptions(data):
    yield "truncated", data[: len(data) // 2]
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    yield "flipped byte", bytes(flipped)
    yield "empty", b""
    yield "appended", data + b"\0"
    yield "wrong magic", b"ASCACHE\x03" + data[8:]


def test_damaged_entries_are_misses_removed_with_one_notice(tmp_path, capsys):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 2})
    path = cache.put(key, _arrays())
    good = path.read_bytes()
    for name, data in _corruptions(good):
        path.write_bytes(data)
        assert cache.get(key) is None, name
        assert not path.exists(), name
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and "removed damaged entry" in lines[0], (name, lines)
        assert "rendered again" in lines[0]
        cache.put(key, _arrays())


def _rewrite_payload(path, change):
    """Rewrite an entry's archive with ``change(arrays)`` and a matching file checksum."""
    data = path.read_bytes()
    with np.load(io.BytesIO(data[40:])) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    payload = buf.getvalue()
    path.write_bytes(data[:8] + hashlib.sha256(payload).digest() + payload)


def test_consistent_file_with_wrong_array_checksum_is_a_miss(tmp_path, capsys):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 3})
    path = cache.put(key, _arrays())

    def change(arrays):
        arrays["a"] = arrays["a"] + 1  # data changed, array checksum kept

    _rewrite_payload(path, change)
    assert cache.get(key) is None and not path.exists()
    assert "array checksum mismatch" in capsys.readouterr().err


def test_entry_of_another_key_is_a_miss(tmp_path, capsys):
    cache = RenderCache(tmp_path)
    key_a, key_b = cache_key({"x": "a"}), cache_key({"x": "b"})
    path_a = cache.put(key_a, _arrays(1))
    path_b = cache.put(key_b, _arrays(2))
    path_b.write_bytes(path_a.read_bytes())  # swapped
    assert cache.get(key_b) is None and not path_b.exists()
    assert "another key" in capsys.readouterr().err
    _assert_same(cache.get(key_a), _arrays(1))


def test_folder_where_an_entry_goes_is_removed(tmp_path):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 4})
    (cache.path(key) / "inner").mkdir(parents=True)
    assert cache.get(key) is None and not cache.path(key).exists()
    (cache.path(key) / "inner").mkdir(parents=True)
    assert cache.put(key, _arrays()) is not None  # a put replaces it too
    _assert_same(cache.get(key), _arrays())


def test_entry_replaced_by_another_process_while_read_is_kept(tmp_path, monkeypatch):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 5})
    path = cache.put(key, _arrays())
    path.write_bytes(b"damaged")
    real = cache_module._decode

    def decode_then_replaced(data, k):
        cache_module._write_atomic(path, cache_module._encode(k, _arrays()))  # the other one
        return real(data, k)

    monkeypatch.setattr(cache_module, "_decode", decode_then_replaced)
    assert cache.get(key) is None
    monkeypatch.setattr(cache_module, "_decode", real)
    _assert_same(cache.get(key), _arrays())  # the good entry written meanwhile was kept


def test_format_1_entries_are_never_read_and_count_towards_the_cap(tmp_path):
    cache = RenderCache(tmp_path, max_bytes=10_000)
    key = cache_key({"x": 6})
    old = tmp_path / key[:2] / f"{key}.npz"
    old.parent.mkdir()
    np.savez(old, a=np.zeros(2000, np.float32))  # 8 kB of another format
    assert cache.get(key) is None and old.exists()  # ignored, not misread nor removed
    usage = cache.usage()
    assert (usage.entries, usage.other_entries) == (0, 1) and usage.other_bytes > 8000
    os.utime(old, (1, 1))  # last used long ago
    noise = np.random.default_rng(0).random(2000).astype(np.float32)  # 8 kB, incompressible
    cache.put(key, {"a": noise})  # over the cap together: the old one goes
    assert not old.exists() and cache.usage().entries == 1


def test_cache_key_depends_on_every_part():
    base = {"scene": "abc", "rig": {"f": 600.0}, "arr": np.zeros(3), "spp": 4}
    k0 = cache_key(base)
    assert cache_key(dict(base)) == k0
    for change in ({"scene": "abd"}, {"rig": {"f": 600.0000001}}, {"arr": np.ones(3)},
                   {"arr": np.zeros(3, np.float32)}, {"spp": 1}):
        assert cache_key({**base, **change}) != k0


def test_default_folder_cap_and_resolve(tmp_path, monkeypatch):
    monkeypatch.delenv("ACTIVESTEREO_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "activestereo"  # beside numba's kernels
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    assert resolve_cache(True).root == tmp_path / "c"
    assert resolve_cache(False) is None
    with pytest.raises(ValueError):
        resolve_cache(3)
    assert default_max_bytes() == 4e9
    monkeypatch.setenv("ACTIVESTEREO_CACHE_MAX_GB", "0.5")
    assert RenderCache().max_bytes == 5e8
    monkeypatch.setenv("ACTIVESTEREO_CACHE_MAX_GB", "inf")
    assert RenderCache().max_bytes == float("inf")
    for bad in ("0", "-1", "nan", "4GB"):
        monkeypatch.setenv("ACTIVESTEREO_CACHE_MAX_GB", bad)
        with pytest.raises(ValueError, match="ACTIVESTEREO_CACHE_MAX_GB"):
            RenderCache()


def _entry_bytes(tmp_path):
    probe = RenderCache(tmp_path / "probe")
    return probe.put(cache_key({"probe": 1}), _arrays()).stat().st_size


def test_least_recently_used_entries_are_evicted_after_a_put(tmp_path):
    size = _entry_bytes(tmp_path)
    cache = RenderCache(tmp_path / "c", max_bytes=3.5 * size)
    keys = [cache_key({"n": i}) for i in range(5)]
    for i, key in enumerate(keys[:3]):
        cache.put(key, _arrays())
        os.utime(cache.path(key), (1000 + i, 1000 + i))  # put in this order, long ago
    cache_module._mine.clear()  # ... by another process
    assert cache.get(keys[0]) is not None  # a hit makes it the most recently used
    cache.put(keys[3], _arrays())
    assert [k in cache for k in keys[:4]] == [True, False, True, True]
    cache.put(keys[4], _arrays())
    assert [k in cache for k in keys] == [True, False, False, True, True]
    assert cache.usage().total_bytes <= 3.5 * size


def test_a_run_larger_than_the_cap_keeps_its_first_renders_for_its_rerun(tmp_path, capsys,
                                                                        monkeypatch):
    size = _entry_bytes(tmp_path)
    cache = RenderCache(tmp_path / "c", max_bytes=3.5 * size)
    keys = [cache_key({"n": i}) for i in range(6)]
    for key in keys:  # the first run: its renders, in order
        assert cache.get(key) is None
        cache.put(key, _arrays())
    assert [k in cache for k in keys] == [True] * 3 + [False] * 3
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "full of this run's renders" in err[0]
    monkeypatch.setattr(cache_module, "_opened", {})  # the rerun, another process
    monkeypatch.setattr(cache_module, "_mine", {})
    time.sleep(0.01)
    hits = [cache.get(key) is not None for key in keys]
    for key, hit in zip(keys, hits, strict=True):
        if not hit:
            cache.put(key, _arrays())
    assert hits == [True] * 3 + [False] * 3  # plain LRU would have left it nothing to reuse
    assert cache.usage().total_bytes <= 3.5 * size


def test_entry_larger_than_the_cap_is_not_stored(tmp_path, capsys):
    cache = RenderCache(tmp_path, max_bytes=100)
    assert cache.put(cache_key({"x": 7}), _arrays()) is None
    assert cache.put(cache_key({"x": 8}), _arrays()) is None
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "larger than the cap" in err[0]
    assert cache.usage().entries == 0


def test_clean_all_older_than_and_max_size(tmp_path):
    size = _entry_bytes(tmp_path)
    cache = RenderCache(tmp_path / "c")
    keys = [cache_key({"n": i}) for i in range(4)]
    now = time.time()
    for i, key in enumerate(keys):  # last used 4, 3, 2 and 1 days ago
        cache.put(key, _arrays())
        os.utime(cache.path(key), (now - (4 - i) * 86400,) * 2)
    removed = cache.clean(older_than_s=2.5 * 86400)
    assert {f.path for f in removed} == {cache.path(k) for k in keys[:2]}
    assert len(cache.clean(max_bytes=1.5 * size)) == 1 and keys[3] in cache
    assert len(cache.clean()) == 1 and cache.usage().entries == 0


def _gone_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_left_over_temporaries_are_swept_when_the_cache_is_opened(tmp_path):
    cache = RenderCache(tmp_path)
    key = cache_key({"x": 9})
    folder = tmp_path / key[:2]
    folder.mkdir()
    host, old = cache_module.HOST, time.time() - 3600
    names = {
        "dead": f".{key}.{host}.{_gone_pid()}.0a1b.tmp",  # kill -9: its writer is gone
        "alive": f".{key}.{host}.{os.getpid()}.0a1c.tmp",  # a write in progress
        "old_other_host": f".{key}.elsewhere.12.0a1d.tmp",
        "new_other_host": f".{key}.elsewhere.13.0a1d.tmp",
        "old_format_1": f".{key}.npz.k2j4xx.tmp",  # sim.io' naming, format 1
        "not_ours": "notes.txt",
    }
    for what, name in names.items():
        (folder / name).write_bytes(b"x")
        if what.startswith("old") or what == "alive":
            os.utime(folder / name, (old, old))
    assert cache.get(key) is None  # the first use opens the folder
    left = {p.name for p in folder.iterdir()}
    assert left == {names["alive"], names["new_other_host"], names["not_ours"]}


def test_unusable_folder_renders_without_the_cache_with_one_notice(
        tmp_path, capsys, small_rig, wall_scene, stripes):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    reference = render.render_capture(wall_scene, small_rig, stripes, cache=False)
    for _ in range(2):
        cap = render.render_capture(wall_scene, small_rig, stripes, cache=blocker / "cache")
        assert cap.left.tobytes() == reference.left.tobytes()
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "rendering goes on without" in err[0], err
    assert blocker.read_text() == "not a folder"


def test_read_only_or_full_disk_stops_writes_with_one_notice(tmp_path, capsys, monkeypatch):
    def refuse(path, data):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    cache = RenderCache(tmp_path)
    kept = cache_key({"x": "kept"})
    cache.put(kept, _arrays())
    monkeypatch.setattr(cache_module, "_write_atomic", refuse)
    assert cache.put(cache_key({"x": 10}), _arrays()) is None
    assert RenderCache(tmp_path).put(cache_key({"x": 11}), _arrays()) is None
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], err
    _assert_same(cache.get(kept), _arrays())  # reads go on


_HAMMER = """
import sys
import numpy as np
from sim.cache import RenderCache, cache_key
root, cap, seed = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
cache = RenderCache(root, max_bytes=cap)
rng = np.random.default_rng(seed)
for _ in range(80):
    n = int(rng.integers(6))
    want = np.random.default_rng(n).random((30, 40)).astype(np.float32)
    key = cache_key({"n": n})
    if rng.random() < 0.5:
        cache.put(key, {"a": want})
    else:
        got = cache.get(key)
        assert got is None or got["a"].tobytes() == want.tobytes()
"""


def test_two_processes_share_a_capped_folder(tmp_path):
    """Two writers and readers at once, evicting the same old entries: no error, never a wrong
    array, the cap holds and no temporary file is left."""
    root = tmp_path / "c"
    old = RenderCache(root)
    for n in range(10, 16):  # entries of an earlier run, to evict
        entry = old.put(cache_key({"n": n}),
                        {"a": np.random.default_rng(n).random((30, 40)).astype(np.float32)})
        os.utime(entry, (1000 + n, 1000 + n))
    cap = 3.5 * entry.stat().st_size
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([sys.executable, "-c", _HAMMER, str(root), str(cap), str(seed)],
                              stderr=subprocess.PIPE, text=True, env=env) for seed in (1, 2)]
    for proc in procs:
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        assert all("is full of this run's renders" in line for line in err.splitlines()), err
    usage = RenderCache(root).usage()
    assert 0 < usage.total_bytes <= cap and usage.temporaries == 0
    assert not any(f"{cache_key({'n': n})}" in str(f.path) for f in RenderCache(root).files()
                   for n in range(10, 13))  # the oldest went


def test_render_cache_hit_and_rerender_of_corrupt_entry(tmp_path, monkeypatch, small_rig,
                                                        wall_scene, stripes):
    calls = []
    real = renderer.FrameRenderer.render

    def counting(self, *a, **k):
        calls.append(1)
        return real(self, *a, **k)

    monkeypatch.setattr(renderer.FrameRenderer, "render", counting)
    first = render.render_clean(wall_scene, small_rig, stripes, cache=tmp_path)
    second = render.render_clean(wall_scene, small_rig, stripes, cache=tmp_path)
    assert len(calls) == 1
    _assert_same(second.to_arrays(), first.to_arrays())
    entries = list(tmp_path.rglob("*.entry"))
    assert len(entries) == 1
    entries[0].write_bytes(entries[0].read_bytes()[:1000])  # a partial write
    third = render.render_clean(wall_scene, small_rig, stripes, cache=tmp_path)
    assert len(calls) == 2
    _assert_same(third.to_arrays(), first.to_arrays())
    # any change to what made the render is a new entry
    render.render_clean(wall_scene, small_rig, stripes * 0.5, cache=tmp_path)
    assert len(calls) == 3 and len(list(tmp_path.rglob("*.entry"))) == 2


def test_cli_cache_info_and_clean(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path))
    monkeypatch.setenv("ACTIVESTEREO_CACHE_MAX_GB", "0.5")
    cache = RenderCache()
    for i in range(3):
        cache.put(cache_key({"n": i}), _arrays(i))
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path) in out and "in 3 entries" in out and "cap: 500.0 MB" in out
    assert main(["cache", "clean", "--older-than", "1"]) == 0
    assert "removed 0 entries" in capsys.readouterr().out
    assert main(["cache", "clean", "--max-size", "1kB"]) == 0
    assert "left: 0 entries" in capsys.readouterr().out
    cache.put(cache_key({"n": 0}), _arrays())
    assert main(["cache", "clean"]) == 0
    assert "removed 1 entry" in capsys.readouterr().out and cache.usage().entries == 0
    for bad in (["--max-size", "12"], ["--max-size", "lots"], ["--older-than", "nan"]):
        try:
            status = main(["cache", "clean", *bad])
        except SystemExit as stop:
            status = stop.code
        assert status == 2
        assert bad[0] in capsys.readouterr().err


class _Stop(Exception):
    """Raised by the stand-ins below to stop before any work."""


def test_reproduce_no_cache_reaches_render_capture(monkeypatch, tmp_path):
    import experiments.paper.reproduce as reproduce_module
    from experiments.cli import build_parser
    from experiments.cli import reproduce as command

    seen = {}

    def fake_reproduce(config):
        seen["config"] = config
        raise _Stop

    monkeypatch.setattr(reproduce_module, "reproduce", fake_reproduce)
    out = str(tmp_path / "out")
    for argv, cached in ((["reproduce", "--out", out, "--no-cache"], False),
                         (["reproduce", "--out", out], True)):
        with pytest.raises(_Stop):
            command.run(build_parser().parse_args(argv))
        assert seen["config"].cache is cached
        assert "cache" not in seen["config"].to_dict()  # not a setting of the results

    def fake_render_capture(*a, **k):
        seen["cache"] = k["cache"]
        raise _Stop

    monkeypatch.setattr(reproduce_module, "render_capture", fake_render_capture)
    config = reproduce_module.ReproduceConfig(cache=False)
    with pytest.raises(_Stop):
        reproduce_module._capture("wall", Rig.default(0.1), None, 1, config, seed=0)
    assert seen["cache"] is False


def test_cache_clean_removes_stale_compiled_kernels_only(tmp_path, monkeypatch, capsys):
    """`cache clean` removes numba's folders of other code versions (never read again) and
    keeps this version's and anything not named like a kernel folder."""
    from experiments.cli import main
    from stereo.numba_policy import numba_cache_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path / "renders"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    current = numba_cache_dir()
    stale = current.parent / "0123456789abcdef"
    other = current.parent / "notes"
    for folder in (current, stale, other):
        folder.mkdir(parents=True)
        (folder / "k.nbc").write_bytes(b"x" * 100)
    assert main(["cache", "info"]) == 0
    assert "1 folders of other code versions" in capsys.readouterr().out
    assert main(["cache", "clean", "--older-than", "1"]) == 0  # a partial clean keeps kernels
    assert stale.is_dir()
    assert main(["cache", "clean"]) == 0
    assert "compiled kernels of 1 other code versions" in capsys.readouterr().out
    assert current.is_dir() and other.is_dir() and not stale.exists()


_OTHER_PROCESS = """
import sys
import numpy as np
from sim.cache import RenderCache, cache_key
cache = RenderCache(sys.argv[1], max_bytes=float(sys.argv[2]))
rng = np.random.default_rng(0)
for i in range(6):
    cache.put(cache_key({"other": i}), {"a": rng.random((30, 40)).astype(np.float32),
                                        "b": np.arange(10, dtype=np.int16)})
"""


def test_another_process_s_entries_are_not_this_run_s(tmp_path, capsys):
    """Entries another process stored meanwhile are evicted before this run's own, and never
    count as this run's: this process keeps storing its renders."""
    size = _entry_bytes(tmp_path)
    root = tmp_path / "c"
    cache = RenderCache(root, max_bytes=4.5 * size)
    mine = [cache_key({"mine": i}) for i in range(4)]
    cache.put(mine[0], _arrays())
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", _OTHER_PROCESS, str(root), str(4.5 * size)],
                   env=env, check=True)
    for key in mine[1:]:  # (the other process may have evicted mine[0], its oldest)
        assert cache.put(key, _arrays()) is not None
    assert all(key in cache for key in mine[1:])  # the other's entries went first
    assert "full of this run's renders" not in capsys.readouterr().err
