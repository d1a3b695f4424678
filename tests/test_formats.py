"""sim.io: PFM, PNG, Middlebury calib.txt, PLY point clouds, atomic writes."""

from __future__ import annotations

import numpy as np
import pytest

from sim.io import (
    atomic_write_text,
    link_identical_files,
    read_calib_txt,
    read_pfm,
    read_png,
    write_calib_txt,
    write_json,
    write_pfm,
    write_ply,
    write_png,
)

# ------------------------------------------------------------------------------------ PFM


def test_pfm_bytes_follow_the_spec(tmp_path):
    img = np.arange(12, dtype=np.float32).reshape(3, 4)
    path = write_pfm(tmp_path / "a.pfm", img)
    raw = path.read_bytes()
    header = b"Pf\n4 3\n-1.0\n"
    assert raw.startswith(header)
    body = np.frombuffer(raw[len(header):], dtype="<f4").reshape(3, 4)
    # rows are stored bottom-to-top
    np.testing.assert_array_equal(body, img[::-1])


def test_pfm_round_trip_nan_becomes_inf(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.normal(size=(5, 7)).astype(np.float32)
    img[1, 2] = np.nan
    img[3, 4] = np.inf
    back = read_pfm(write_pfm(tmp_path / "a.pfm", img))
    assert back.dtype == np.float32 and back.shape == (5, 7)
    assert back[1, 2] == np.inf and back[3, 4] == np.inf
    finite = np.isfinite(img)
    np.testing.assert_array_equal(back[finite], img[finite])


def test_pfm_big_endian_written_by_hand(tmp_path):
    img = np.array([[1.5, -2.25, 3.0], [np.inf, 0.125, 1e6]], dtype=np.float32)
    data = b"Pf\n3 2\n1.0\n" + img[::-1].astype(">f4").tobytes()
    (tmp_path / "be.pfm").write_bytes(data)
    np.testing.assert_array_equal(read_pfm(tmp_path / "be.pfm"), img)


def test_pfm_header_tokens_on_separate_lines(tmp_path):
    img = np.array([[1.0, 2.0], [3.0, 4.0]], dtype=np.float32)
    data = b"Pf\n2\n2\n-1\n" + img[::-1].astype("<f4").tobytes()
    (tmp_path / "x.pfm").write_bytes(data)
    np.testing.assert_array_equal(read_pfm(tmp_path / "x.pfm"), img)


def test_pfm_three_channels(tmp_path):
    rng = np.random.default_rng(1)
    img = rng.random((4, 3, 3)).astype(np.float32)
    back = read_pfm(write_pfm(tmp_path / "c.pfm", img))
    np.testing.assert_array_equal(back, img)
    # big-endian colour file by hand: pixels interleaved RGB, rows bottom-to-top
    data = b"PF\n3 4\n1.0\n" + img[::-1].astype(">f4").tobytes()
    (tmp_path / "cbe.pfm").write_bytes(data)
    np.testing.assert_array_equal(read_pfm(tmp_path / "cbe.pfm"), img)


def test_pfm_truncated_and_malformed(tmp_path):
    img = np.ones((4, 5), np.float32)
    raw = write_pfm(tmp_path / "a.pfm", img).read_bytes()
    (tmp_path / "short.pfm").write_bytes(raw[:-3])
    with pytest.raises(ValueError, match="truncated"):
        read_pfm(tmp_path / "short.pfm")
    (tmp_path / "hdr.pfm").write_bytes(b"Pf\n5")
    with pytest.raises(ValueError, match="truncated"):
        read_pfm(tmp_path / "hdr.pfm")
    (tmp_path / "magic.pfm").write_bytes(b"P6\n5 4\n-1.0\n" + bytes(80))
    with pytest.raises(ValueError, match="not a PFM"):
        read_pfm(tmp_path / "magic.pfm")
    (tmp_path / "size.pfm").write_bytes(b"Pf\nfive 4\n-1.0\n" + bytes(80))
    with pytest.raises(ValueError, match="malformed"):
        read_pfm(tmp_path / "size.pfm")
    with pytest.raises(ValueError, match="PFM needs"):
        write_pfm(tmp_path / "bad.pfm", np.zeros((2, 2, 2), np.float32))


def _pfm_error(tmp_path, data: bytes) -> str:
    (tmp_path / "x.pfm").write_bytes(data)
    with pytest.raises(ValueError) as info:
        read_pfm(tmp_path / "x.pfm")
    message = str(info.value)
    assert "\n" not in message and str(tmp_path / "x.pfm") in message, message
    return message


def test_pfm_garbage_shows_a_short_escaped_prefix(tmp_path):
    for garbage in (bytes(range(256)) * 8, b"\xff" * 100 + b" 2 2 -1\n", b"GIF89a" + bytes(99)):
        message = _pfm_error(tmp_path, garbage)
        assert "not a PFM file" in message and "'Pf' (grey) or 'PF' (colour)" in message
        rest = message.replace(str(tmp_path / "x.pfm"), "")
        assert len(rest) < 300 and rest.isascii() and rest.isprintable(), message


@pytest.mark.parametrize("header,needle", [
    (b"Pf\n-4 3\n-1.0\n", "width and height must be >= 1, got -4 x 3"),
    (b"Pf\n4 0\n-1.0\n", "width and height must be >= 1, got 4 x 0"),
    (b"Pf\n4 3\n0\n", "scale must be a non-zero finite number"),
    (b"Pf\n4 3\nnan\n", "got nan"),
    (b"Pf\n4 3\n-inf\n", "got -inf"),
    (b"PF\n4 3\n-1.0\n", "the header says 4 x 3 x 3 float32 (144 bytes), the file has 48 after "
                          "the header; the data fits one channel: should the magic be Pf?"),
    (b"Pf\n2 3\n-1.0\n", "PFM data longer than its header says"),
])
def test_pfm_bad_headers_are_one_line(tmp_path, header, needle):
    assert needle in _pfm_error(tmp_path, header + np.ones(12, "<f4").tobytes())


def test_pfm_huge_declared_size_is_refused_before_allocating(tmp_path):
    import tracemalloc

    tracemalloc.start()
    message = _pfm_error(tmp_path, b"Pf\n100000000 100000000\n-1.0\n" + bytes(64))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert "PFM data truncated: the header says 100000000 x 100000000 float32" in message
    assert peak < 100_000


def test_pfm_with_a_few_trailing_bytes_still_reads(tmp_path):
    img = np.arange(6, dtype=np.float32).reshape(2, 3)
    (tmp_path / "t.pfm").write_bytes(write_pfm(tmp_path / "a.pfm", img).read_bytes() + b"\n")
    np.testing.assert_array_equal(read_pfm(tmp_path / "t.pfm"), img)


# ------------------------------------------------------------------------------------ PNG


@pytest.mark.parametrize("dtype,shape", [(np.uint8, (5, 6)), (np.uint16, (5, 6)),
                                         (np.uint8, (5, 6, 3))])
def test_png_exact_round_trip(tmp_path, dtype, shape):
    rng = np.random.default_rng(2)
    img = rng.integers(0, np.iinfo(dtype).max, size=shape, endpoint=True).astype(dtype)
    back = read_png(write_png(tmp_path / "a.png", img))
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, img)


def test_png_rgb_channel_order(tmp_path):
    import cv2

    img = np.zeros((2, 2, 3), np.uint8)
    img[..., 0] = 200  # red
    write_png(tmp_path / "r.png", img)
    bgr = cv2.imread(str(tmp_path / "r.png"), cv2.IMREAD_UNCHANGED)
    assert (bgr[..., 2] == 200).all() and (bgr[..., 0] == 0).all()


def test_png_errors(tmp_path):
    with pytest.raises(ValueError, match="uint8 or uint16"):
        write_png(tmp_path / "f.png", np.zeros((2, 2), np.float32))
    with pytest.raises(FileNotFoundError):
        read_png(tmp_path / "missing.png")


# ------------------------------------------------------------------------------- calib.txt

MIDDLEBURY_CALIB = """cam0=[4161.221 0 1445.577; 0 4161.221 984.686; 0 0 1]
cam1=[4161.221 0 1654.636; 0 4161.221 984.686; 0 0 1]
doffs=209.059
baseline=176.252
width=2880
height=1988
ndisp=280
isint=0
vmin=33
vmax=218
dyavg=0
dymax=0
"""


def test_read_middlebury_calib_text(tmp_path):
    (tmp_path / "calib.txt").write_text(MIDDLEBURY_CALIB)
    c = read_calib_txt(tmp_path / "calib.txt")
    np.testing.assert_array_equal(c["cam0"], [[4161.221, 0, 1445.577], [0, 4161.221, 984.686],
                                              [0, 0, 1]])
    assert c["cam1"][0, 2] == 1654.636
    # doffs = cx1 - cx0 in a Middlebury file
    assert c["doffs"] == pytest.approx(c["cam1"][0, 2] - c["cam0"][0, 2])
    assert c["baseline"] == 176.252
    assert c["width"] == 2880 and isinstance(c["width"], int)
    assert c["height"] == 1988 and c["ndisp"] == 280 and isinstance(c["ndisp"], int)
    assert c["vmin"] == 33 and c["vmax"] == 218


def test_calib_round_trip(tmp_path):
    k = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    calib = {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": 100.0, "width": 640,
             "height": 480, "ndisp": 64, "vmin": 20.0, "vmax": 60.0}
    back = read_calib_txt(write_calib_txt(tmp_path / "calib.txt", calib))
    np.testing.assert_array_equal(back["cam0"], k)
    np.testing.assert_array_equal(back["cam1"], k)
    for key in ("doffs", "baseline", "width", "height", "ndisp", "vmin", "vmax"):
        assert back[key] == calib[key]
    assert isinstance(back["ndisp"], int)


def test_calib_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_calib_txt(tmp_path / "none.txt")
    (tmp_path / "a.txt").write_text("cam0=[1 0 0; 0 1 0; 0 0 1]\nbaseline=1\n")
    with pytest.raises(ValueError, match="cam1"):
        read_calib_txt(tmp_path / "a.txt")
    (tmp_path / "b.txt").write_text(MIDDLEBURY_CALIB + "garbage line\n")
    with pytest.raises(ValueError, match="key=value"):
        read_calib_txt(tmp_path / "b.txt")
    (tmp_path / "c.txt").write_text(MIDDLEBURY_CALIB.replace("ndisp=280", "ndisp=lots"))
    with pytest.raises(ValueError, match="ndisp"):
        read_calib_txt(tmp_path / "c.txt")



# ------------------------------------------------------------------------------------- PLY


def test_ply_points_header_and_body(tmp_path):
    pts = np.array([[0.5, -1.0, 2.0], [1.25, 0.0, 3.5]])
    rgb = np.array([[1, 2, 3], [250, 251, 252]], np.uint8)
    raw = write_ply(tmp_path / "p.ply", pts, rgb, comment="two points").read_bytes()
    header = (b"ply\nformat binary_little_endian 1.0\ncomment two points\nelement vertex 2\n"
              b"property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
              b"property uchar green\nproperty uchar blue\nend_header\n")
    assert raw.startswith(header) and len(raw) == len(header) + 2 * 15
    body = np.frombuffer(raw[len(header):], dtype=[("p", "<f4", 3), ("c", "u1", 3)])
    np.testing.assert_array_equal(body["p"], pts)
    np.testing.assert_array_equal(body["c"], rgb)


def test_ply_points_read_by_trimesh(tmp_path):
    import trimesh

    rng = np.random.default_rng(3)
    pts = rng.normal(size=(50, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (50, 3), dtype=np.uint8)
    cloud = trimesh.load(write_ply(tmp_path / "c.ply", pts, rgb))
    np.testing.assert_array_equal(cloud.vertices, pts)
    np.testing.assert_array_equal(cloud.colors[:, :3], rgb)
    bare = trimesh.load(write_ply(tmp_path / "b.ply", pts))
    np.testing.assert_array_equal(bare.vertices, pts)


def test_ply_points_errors(tmp_path):
    with pytest.raises(ValueError, match="points must be"):
        write_ply(tmp_path / "a.ply", np.zeros((3, 2)))
    with pytest.raises(ValueError, match="colours must be uint8"):
        write_ply(tmp_path / "a.ply", np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="one line"):
        write_ply(tmp_path / "a.ply", np.zeros((3, 3)), comment="a\nb")
    assert not list(tmp_path.iterdir())

def test_atomic_write_leaves_no_temp_files(tmp_path):
    write_json(tmp_path / "r.json", {"a": np.float32(1.5), "b": np.arange(3)})
    write_pfm(tmp_path / "d.pfm", np.zeros((2, 2), np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.pfm", "r.json"]
    assert '"a": 1.5' in (tmp_path / "r.json").read_text()


def test_json_is_strict_with_non_finite_floats_as_null(tmp_path):
    import json

    obj = {"rms": float("nan"), "inf": [1.5, float("inf")], "map": np.array([np.nan, 2.0]),
           "f32": np.float32("-inf"), "ok": (np.int64(3), "x")}
    text = write_json(tmp_path / "r.json", obj).read_text()

    def refuse(token):
        raise AssertionError(f"non-standard JSON token {token}")

    assert json.loads(text, parse_constant=refuse) == {
        "rms": None, "inf": [1.5, None], "map": [None, 2.0], "f32": None, "ok": [3, "x"]}
    finite = {"a": [0.1, 2.5e-300], "b": np.arange(3) / 3}
    assert write_json(tmp_path / "f.json", finite).read_text() == \
        json.dumps(finite, indent=2, sort_keys=True, default=lambda a: a.tolist()) + "\n"
    loose = write_json(tmp_path / "l.json", {"a": float("nan")}, strict=False).read_text()
    assert "NaN" in loose


def test_atomic_write_gives_ordinary_permissions(tmp_path):
    import os
    import stat

    umask = os.umask(0)
    os.umask(umask)
    path = atomic_write_text(tmp_path / "x.txt", "hello")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def _tree(root, files):
    for name, text in files.items():
        atomic_write_text(root / name, text)
    return [root / name for name in files]


def test_identical_files_become_one_file_and_stay_apart_on_rewrite(tmp_path):
    import os

    a, b, c, d, e = _tree(tmp_path, {"x/gt.pfm": "same" * 100, "y/gt.pfm": "same" * 100,
                                     "y/z/gt.pfm": "same" * 100, "y/im.png": "other" * 80,
                                     "x/im.png": "diff " * 80})
    assert link_identical_files([tmp_path / "x", tmp_path / "y", tmp_path / "missing"]) \
        == (2, 800)
    assert os.path.samefile(a, b) and os.path.samefile(a, c) and a.stat().st_nlink == 3
    assert not os.path.samefile(d, e) and d.stat().st_nlink == 1  # same size, other bytes
    assert [p.read_text() for p in (a, b, c)] == ["same" * 100] * 3
    assert sorted(p.name for p in tmp_path.rglob("*")) == \
        ["gt.pfm", "gt.pfm", "gt.pfm", "im.png", "im.png", "x", "y", "z"]  # no temporaries
    assert link_identical_files([tmp_path]) == (0, 0)  # a rerun reads nothing new
    atomic_write_text(b, "new" * 10)  # a writer replaces the file: its twins keep their bytes
    assert a.read_text() == c.read_text() == "same" * 100 and b.read_text() == "new" * 10


def test_a_group_linked_before_joins_its_twin_and_frees_its_blocks(tmp_path):
    import os

    a, b, c = _tree(tmp_path, {"main/gt": "g" * 64, "twin/gt": "g" * 64, "twin/gt2": "g" * 64})
    assert link_identical_files([tmp_path / "twin"]) == (1, 64)
    assert link_identical_files([tmp_path / "main", tmp_path / "twin"]) == (2, 64)
    assert os.path.samefile(a, b) and os.path.samefile(a, c)


def test_without_hard_links_the_copies_stay(tmp_path, monkeypatch):
    import os

    a, b = _tree(tmp_path, {"a": "q" * 50, "b": "q" * 50})

    def refuse(*_):
        raise PermissionError("hard links not permitted")

    monkeypatch.setattr(os, "link", refuse)
    assert link_identical_files([tmp_path]) == (0, 0)
    assert not os.path.samefile(a, b) and b.read_text() == "q" * 50
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]
