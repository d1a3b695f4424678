"""Fuzz the render cache: a few hundred seeded corruptions of an entry (byte flips,
truncations, zeroed zip headers and directories, other compression methods, wrong checksums,
an entry of another key, empty files, a folder in its place, other formats). Each is detected
(one notice), removed and re-rendered, the capture equal byte for byte to the uncached one;
never a crash, never a wrong array."""

import hashlib
import re
import shutil

import numpy as np
import pytest

import scenes
from sim import cache as cache_module
from sim.cache import RenderCache
from sim.geometry import Rig
from sim.patterns import pattern_set
from sim.render import render_capture, renderer

N_CASES = 300
SEED = 15
_HEAD = 40  # magic (8 bytes) + the file's sha256 (32)


def _reseal(data: bytes, payload: bytes) -> bytes:
    """``payload`` behind ``data``'s magic with a matching file checksum, so that it reaches
    the archive reader."""
    return data[:8] + hashlib.sha256(payload).digest() + payload


def _signature_offsets(payload: bytes, signature: bytes) -> list[int]:
    return [m.start() for m in re.finditer(re.escape(signature), payload)]


def _corrupt(kind: str, good: bytes, other_key_entry: bytes, format_1: bytes,
             rng: np.random.Generator):
    """The damaged bytes of ``kind`` (or "folder" / "folder with a file")."""
    payload = good[_HEAD:]
    resealed = kind.endswith("+resealed")
    base = kind.removesuffix("+resealed")
    target = bytearray(payload if resealed else good)
    if base == "flip":
        for pos in rng.integers(0, len(target), size=rng.integers(1, 9)):
            target[pos] ^= int(rng.integers(1, 256))
    elif base == "truncate":
        del target[int(rng.integers(0, len(target))):]
    elif base in ("zero local header", "zero central directory", "zero end record"):
        signature, length = {"zero local header": (b"PK\x03\x04", 30),
                             "zero central directory": (b"PK\x01\x02", 46),
                             "zero end record": (b"PK\x05\x06", 22)}[base]
        offsets = _signature_offsets(bytes(target), signature)
        start = int(rng.choice(offsets))
        end = len(target) if rng.random() < 0.3 else start + length  # or all from there on
        target[start:end] = bytes(len(target[start:end]))
    elif base == "compression method":  # the NotImplementedError / LZMAError
        signature, field = ((b"PK\x03\x04", 8) if rng.random() < 0.5 else (b"PK\x01\x02", 10))
        start = int(rng.choice(_signature_offsets(bytes(target), signature)))
        method = int(rng.choice([1, 9, 12, 14, 99, 0]))
        target[start + field:start + field + 2] = method.to_bytes(2, "little")
    elif base == "wrong checksum":
        target[8:_HEAD] = rng.bytes(32)
    elif base == "appended":
        target += rng.bytes(int(rng.integers(1, 64)))
    elif base == "garbage":
        target = bytearray(rng.bytes(int(rng.integers(1, 4096))))
    elif base == "other key":
        target = bytearray(other_key_entry)
    elif base == "empty":
        target = bytearray()
    elif base == "format 1":
        target = bytearray(format_1)
    elif base == "other version":
        target[7] = int(rng.choice([1, 3, 255]))
    elif base.startswith("folder"):
        return base
    else:
        raise AssertionError(kind)
    return _reseal(good, bytes(target)) if resealed else bytes(target)


KINDS = ("flip", "flip+resealed", "truncate", "truncate+resealed", "zero local header",
         "zero local header+resealed", "zero central directory",
         "zero central directory+resealed", "zero end record", "zero end record+resealed",
         "compression method+resealed", "wrong checksum", "appended",
         "garbage", "other key", "empty", "format 1", "other version", "folder",
         "folder with a file")


@pytest.fixture(scope="module")
def tiny():
    """A tiny capture's scene, rig (64 x 48 cameras) and patterns (SNB, 3 planes)."""
    rig = Rig.default(scale=0.1)
    p = rig.projector
    patterns = pattern_set("snb", width=p.width, height=p.height, stripe_px=1)
    scene = scenes.load_scene("table")
    return scene, rig, patterns


def _capture_bytes(cap) -> dict[str, bytes]:
    out = {name: getattr(cap, name).tobytes() for name in
           ("left", "right", "radiance_left", "radiance_right", "ambient_left",
            "ambient_right")}
    for side in ("gt_left", "gt_right"):
        for f, gt in enumerate(getattr(cap, side)):
            for name, array in gt.to_arrays(f"{side}{f}_").items():
                out[name] = array.dtype.str.encode() + str(array.shape).encode() + array.tobytes()
    return out


def _arrays_bytes(arrays: dict) -> dict[str, bytes]:
    return {k: v.dtype.str.encode() + str(v.shape).encode() + v.tobytes()
            for k, v in arrays.items()}


def test_damaged_entries_are_rerendered_never_returned(tiny, tmp_path, monkeypatch, capsys):
    scene, rig, patterns = tiny
    for name in ("_reported", "_unreadable", "_unwritable"):
        monkeypatch.setattr(cache_module, name, set())
    monkeypatch.setattr(cache_module, "_opened", {})
    monkeypatch.setattr(cache_module, "_mine", {})
    reference = render_capture(scene, rig, patterns, seed=3, cache=False)
    want = _capture_bytes(reference)

    # every later render of this capture is the one above (the renderer is deterministic:
    # test_cache checks real renders cached and uncached): counted, not recomputed
    real = renderer.FrameRenderer.render
    rendered = {}
    calls = []

    def remembered(self, pats, frame, on_step=None):
        calls.append(frame)
        key = (pats.tobytes(), frame)
        if key not in rendered:
            rendered[key] = real(self, pats, frame, on_step)
        return rendered[key]

    monkeypatch.setattr(renderer.FrameRenderer, "render", remembered)
    cache = RenderCache(tmp_path, max_bytes=float("inf"))
    assert _capture_bytes(render_capture(scene, rig, patterns, seed=3, cache=cache)) == want
    (path,) = tmp_path.rglob("*.entry")
    good = path.read_bytes()
    key = path.name.split(".")[0]
    arrays = cache.get(key)
    other_key = "f" * 64
    other_key_entry = cache_module._encode(other_key, {**arrays, "left": arrays["left"] * 0.5})
    format_1 = (tmp_path / "format1.npz")
    np.savez(format_1, **arrays)
    format_1 = format_1.read_bytes()
    capsys.readouterr()

    rng = np.random.default_rng(SEED)
    seen, harmless = set(), 0
    for case in range(N_CASES):
        kind = KINDS[case % len(KINDS)] if case < len(KINDS) else str(rng.choice(KINDS))
        seen.add(kind)
        damaged = _corrupt(kind, good, other_key_entry, format_1, rng)
        if path.is_dir():
            shutil.rmtree(path)
        path.unlink(missing_ok=True)  # as the previous case left it
        if isinstance(damaged, str):
            path.mkdir()
            if damaged == "folder with a file":
                (path / "inside").write_bytes(b"x")
        else:
            path.write_bytes(damaged)
        before = len(calls)
        if case % 3 == 0:  # a capture: detected, rendered again, stored again
            got = _capture_bytes(render_capture(scene, rig, patterns, seed=3, cache=cache))
            assert got == want, (case, kind)  # never a wrong array
            detected = len(calls) == before + 1
            assert len(calls) == before + detected, (case, kind)
            if detected:
                assert path.is_file() and cache.get(key) is not None, (case, kind)
        else:  # a read: detected and removed
            got = cache.get(key)
            detected = got is None
            if detected:
                assert not path.exists(), (case, kind)
            else:
                assert _arrays_bytes(got) == _arrays_bytes(arrays), (case, kind)
        notices = capsys.readouterr().err.splitlines()
        if detected:
            assert len(notices) == 1 and "removed damaged entry" in notices[0], \
                (case, kind, notices)
        else:
            # a plain hit: flips that cancelled out, or (resealed) a change the archive reader
            # ignores (the local header's compression method): the arrays passed their checksum
            assert damaged == good or kind.endswith("+resealed"), (case, kind)
            assert not notices, (case, kind)
            harmless += 1
    assert seen == set(KINDS) and harmless < N_CASES // 10
