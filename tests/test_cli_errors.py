"""Bad input and failing environments, as a new user meets them: every subcommand answers with
one line "activestereo CMD: error: ..." naming what was wrong and what to pass, exit status 2
for bad input, 1 for the environment (permissions, read-only or full disk, I/O, memory), 130
after Ctrl-C, and no traceback. In process and before any rendering or matching (fast)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import stereo
from experiments.cli import main
from sim.io import write_calib_txt, write_pfm, write_png

H, W = 16, 24


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Paths for the cases: a Middlebury-style dataset ``ds`` (W x H, ndisp 8), a disparity
    ``est`` of its size and ``small`` of another, a plain ``file``, ``garbage`` and ``empty``
    files, an ``emptydir`` and a scene file of ``badyaml``."""
    root = tmp_path_factory.mktemp("inputs")
    ds = root / "ds"
    k = np.array([[20.0, 0, (W - 1) / 2], [0, 20.0, (H - 1) / 2], [0, 0, 1]])
    write_calib_txt(ds / "calib.txt", {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": 100.0,
                                       "width": W, "height": H, "ndisp": 8})
    texture = np.random.default_rng(0).integers(0, 256, (H, W + 2), dtype=np.uint8)
    write_png(ds / "im0.png", texture[:, :W])
    write_png(ds / "im1.png", texture[:, 2:])
    write_pfm(ds / "disp0GT.pfm", np.full((H, W), 2.0, np.float32))
    write_png(ds / "mask0nocc.png", np.full((H, W), 255, np.uint8))
    write_pfm(root / "est.pfm", np.full((H, W), 2.0, np.float32))
    write_pfm(root / "small.pfm", np.full((H, W - 1), 2.0, np.float32))
    (root / "afile").write_text("not a folder\n")
    (root / "garbage.pfm").write_bytes(bytes(range(256)) * 4)
    (root / "empty.pfm").write_bytes(b"")
    (root / "emptydir").mkdir()
    (root / "bad.yaml").write_text("objects: [unclosed\n  - {plane: \n")
    os.mkfifo(root / "fifo.pfm")  # reading it would wait for a writer forever
    (root / "passwd.pfm").write_text("root:x:0:0:root:/root:/bin/bash\n")
    (root / "sweep.yaml").write_text("name: s\ngrid: {wt: [1]}\n")
    (root / "nested.json").write_text('{"x":' * 5000 + "1" + "}" * 5000)
    (root / "v99.json").write_text('{"format": 99, "results": []}')
    return {"ds": ds, "est": root / "est.pfm", "small": root / "small.pfm",
            "file": root / "afile", "garbage": root / "garbage.pfm", "empty": root / "empty.pfm",
            "emptydir": root / "emptydir", "badyaml": root / "bad.yaml",
            "fifo": root / "fifo.pfm", "passwd": root / "passwd.pfm",
            "sweepfile": root / "sweep.yaml", "nested": root / "nested.json",
            "v99": root / "v99.json"}


@pytest.fixture
def fake_engine(monkeypatch):
    """Engine "fake": disparity 2 everywhere, no compiling; ``calls`` counts its runs."""
    from stereo.engines import Engine

    calls = []

    def run(left, right, *, max_disp, **options):
        calls.append(options)
        return np.full(left.shape[-2:], 2.0, np.float32)

    def options(left, right, max_disp, *, window=None):
        """The fake takes a window."""

    monkeypatch.setitem(stereo.ENGINES, "fake", Engine("fake", run, options, "stand-in"))
    return calls


@pytest.fixture(autouse=True)
def _no_rendering(monkeypatch):
    """A case that got past its check must not render for a minute: it fails at once."""
    import experiments.paper.reproduce
    import sim.render

    def refuse(*args, **kwargs):
        raise AssertionError("the case reached rendering")

    monkeypatch.setattr(sim.render, "render_capture", refuse)
    monkeypatch.setattr(experiments.paper.reproduce, "render_capture", refuse)


def run_cli(argv, capsys):
    """(exit status, stderr lines) of ``activestereo ARGV`` in process."""
    capsys.readouterr()
    try:
        status = main([str(a) for a in argv])
    except SystemExit as exc:  # --help only
        status = exc.code
    return status, capsys.readouterr().err.splitlines()


def assert_one_error_line(lines, command, status, expected_status, *texts):
    assert status == expected_status, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"activestereo {command}: error: "), lines
    assert "Traceback" not in lines[0]
    for text in texts:
        assert text in lines[0], (text, lines[0])


# (argv with {placeholders} of `inputs` and {out}: a fresh path, exit status, texts the line
# holds). Status 2: bad input; 1: the environment.
CASES = [
    # ------------------------------------------------------------------------- patterns
    ("patterns snb --out {out} --width nan", 2, "--width"),
    ("patterns snb --out {out} --width -5", 2, "width"),
    ("patterns snb --out {out} --width 1000000", 2, "GiB"),
    ("patterns gray --out {out} --planes 40", 2, "--planes"),
    ("patterns snb --out {out} --stripe-px 0", 2, "stripe"),
    ("patterns snb --out {file}", 2, "--out", "is a file"),
    ("patterns snb --out {file}/sub", 2, "--out", "is a file, not a folder"),
    ("patterns snb --out /sys/patterns", 1, "--out /sys/patterns", "cannot create files"),
    ("patterns snb --out /proc/patterns", 1, "--out /proc/patterns", "cannot create files"),
    ("patterns nope --out {out}", 2, "invalid choice: 'nope'"),
    ("patterns snb", 2, "--out", "--help"),
    # ----------------------------------------------------------------------- uniqueness
    ("uniqueness snb --wt 0", 2, "--wt must be an integer >= 1"),
    ("uniqueness snb --wt 1000000", 2, "GiB"),
    ("uniqueness snb --window-px -5", 2, "window"),
    ("uniqueness snb --row 100000", 2, "row"),
    ("uniqueness snb --width nan", 2, "--width"),
    ("uniqueness snb --window-px 5 --range-stripes 3", 2, "not both"),
    # --------------------------------------------------------------------------- render
    ("render wall --pattern snb --out {out} --scale 0", 2, "--scale must be a finite number > 0"),
    ("render wall --pattern snb --out {out} --scale nan", 2, "--scale", "got nan"),
    ("render wall --pattern snb --out {out} --scale -1", 2, "--scale", "got -1"),
    # a typing error: refused by the rig, not deep inside an allocation (a fuzz of every
    # option found pipeline's "array is too big; `arr.size * arr.dtype.itemsize` ...")
    ("render wall --pattern snb --out {out} --scale 1e9", 2, "pass a scale of at most 32"),
    ("pipeline --out {out} --scale 1e9", 2, "pass a scale of at most 32"),
    ("render wall --pattern snb --out {out} --scale inf", 2, "--scale", "got inf"),
    ("render wall --pattern snb --out {out} --seed -1", 2,
     "--seed must be an integer >= 0, got -1"),
    ("render wall --pattern snb --out {out} --seed 1.5", 2, "--seed", "'1.5'"),
    ("render wall --pattern snb --out {out} --spp 0", 2, "--spp", "perfect square"),
    ("render wall --pattern snb --out {out} --spp 3", 2, "--spp", "perfect square"),
    ("render wall --pattern snb --out {out} --spp -4", 2, "--spp", "got -4"),
    ("render wall --pattern snb --out {out} --spp four", 2, "--spp", "got 'four'"),
    ("render wall --pattern snb --out {out} --projector-psf nan", 2, "--projector-psf", ">= 0"),
    ("render wall --pattern snb --out {out} --projector-psf -1", 2, "--projector-psf", "got -1"),
    ("render wall --pattern snb --out {out} --exposure nan", 2, "--exposure"),
    ("render wall --pattern snb --out {out} --ambient inf", 2, "--ambient"),
    ("render wall --pattern snb --out {out} --baseline 0", 2, "--baseline", "> 0"),
    ("render wall --pattern snb --out {out} --stripe-px 0", 2, "--stripe-px", ">= 1"),
    ("render wall --pattern snb --out {out} --frames 0", 2, "--frames", ">= 1"),
    ("render wall --pattern snb --out {out} --frames many", 2, "--frames", "'many'"),
    ("render wall --pattern snb --out {out} --projector-offset nan,0,0", 2,
     "--projector-offset", "3 comma-separated"),
    ("render wall --pattern snb --out {out} --projector-offset 1,2", 2, "--projector-offset"),
    ("render wall --pattern snb --out {out} --projector-offset -0.1,0,nan", 2,
     "--projector-offset", "'-0.1,0,nan'"),
    ("render wall --pattern snb --out {out} --projector-offset -x,0,0", 2,
     "--projector-offset needs a value", "--projector-offset=VALUE"),
    ("render wall --pattern snb --out {out} --projector-offset=-x,0,0", 2,
     "--projector-offset must be 3", "'-x,0,0'"),
    ("render wall --pattern snb --out {out} --baseline", 2, "--baseline needs a value"),
    ("render wall --pattern stripes --out {out} --scale 0.25", 2,
     "--pattern: unknown pattern 'stripes'"),
    ("render wall --out {out}", 2, "--pattern"),
    ("render wall --pattern snb --scale 0.25 --out {file}", 2, "--out", "is a file"),
    ("render wall --pattern snb --scale 0.25 --out {file}/sub", 2, "is a file, not a folder"),
    ("render wall --pattern snb --scale 0.25 --out /sys/ds", 1, "--out /sys/ds",
     "cannot create files in /sys"),
    ("render wall --pattern snb --scale 0.25 --out /proc/ds", 1, "--out /proc/ds"),
    ("render nosuchscene --pattern snb --scale 0.25 --out {out}", 2, "unknown scene"),
    ("render {empty} --pattern snb --scale 0.25 --out {out}", 2, "empty"),
    ("render {badyaml} --pattern snb --scale 0.25 --out {out}", 2, "bad.yaml"),
    ("render {emptydir} --pattern snb --scale 0.25 --out {out}", 2, "emptydir"),
    # ---------------------------------------------------------------------------- match
    ("match {ds} --engine fake --pfm {ds}", 2, "--pfm", "is a folder", "disparity.pfm"),
    ("match {ds} --engine fake --pfm {file}/d.pfm", 2, "--pfm", "is a file, not a folder"),
    ("match {ds} --engine fake --pfm /sys/d.pfm", 1, "--pfm /sys/d.pfm", "permission denied"),
    ("match {ds} --engine fake --pfm /proc/d.pfm", 1, "--pfm /proc/d.pfm"),
    ("match {ds} --engine fake --pfm {out}.pfm --window -5x5", 2,
     "--window must look like 5x3", "'-5x5'"),
    ("match {ds} --engine fake --pfm {out}.pfm --window=-5x5", 2, "--window", "'-5x5'"),
    ("match {ds} --engine fake --pfm {out}.pfm --window 0x5", 2, "--window", ">= 1"),
    ("match {ds} --engine fake --pfm {out}.pfm --window 5", 2, "--window", "5x3"),
    ("match {ds} --engine fake --pfm {out}.pfm --max-disp -3", 2,
     "--max-disp must be an integer >= 1, got -3"),
    ("match {ds} --engine fake --pfm {out}.pfm --max-disp 0", 2, "--max-disp"),
    ("match {ds} --engine fake --pfm {out}.pfm --max-disp nan", 2, "--max-disp", "'nan'"),
    ("match {ds} --engine fake --pfm {out}.pfm --max-disp 100000", 2,
     "--max-disp 100000 is not less than the image width 24", "--max-disp 23"),
    ("match {ds} --engine fake --pfm {out}.pfm --min-disp -1", 2, "--min-disp", ">= 0"),
    ("match {ds} --engine fake --pfm {out}.pfm --min-disp 8", 2, "--max-disp 10"),
    ("match {ds} --engine fake --pfm {out}.pfm --wt 0", 2, "--wt", ">= 1"),
    ("match {ds} --engine fake --pfm {out}.pfm --start -1", 2, "--start", ">= 0"),
    ("match {ds} --engine fake --pfm {out}.pfm --start 99", 2, "--start"),
    ("match {ds} --engine fake --pfm {out}.pfm --window 5x5 --wt 3", 2, "spatial", "--wt"),
    ("match {ds} --engine fake --pfm {out}.pfm --ply {out}.ply --clip-depth nan", 2,
     "--clip-depth", "inf keeps every point"),
    ("match {ds} --engine fake --pfm {out}.pfm --ply {out}.ply --clip-depth -inf", 2,
     "--clip-depth", "got -inf"),
    ("match {ds} --engine fake --pfm {out}.pfm --clip-depth 2", 2, "--ply"),
    ("match {ds} --engine fake --pfm {out}.pfm --ply {file}/p.ply", 2, "--ply"),
    ("match {ds} --engine fake --pfm {out}.pfm --json {ds}", 2, "--json", "is a folder"),
    ("match {ds} --engine nope --pfm {out}.pfm", 2, "--engine", "bm"),
    ("match {ds} --engine fake --cost nope --pfm {out}.pfm", 2, "--cost", "census"),
    ("match {ds} --engine fake --pfm {out}.pfm --opt nokey", 2, "--opt", "KEY=VALUE"),
    ("match {ds} --engine fake --pfm {out}.pfm --opt foo=1", 2, "foo"),
    ("match {file} --engine fake --pfm {out}.pfm", 2, "is a file", "dataset folder"),
    ("match {out}/nowhere --engine fake --pfm {out}.pfm", 2, "no such dataset folder"),
    ("match {emptydir} --engine fake --pfm {out}.pfm", 2, "emptydir"),
    ("match {ds} --pfm {out}.pfm", 2, "--engine"),
    # ----------------------------------------------------------------------------- eval
    ("eval {ds} {est} --clip-disp nan", 2, "--clip-disp must be a finite number > 0", "got nan"),
    ("eval {ds} {est} --clip-disp -3", 2, "--clip-disp", "got -3"),
    ("eval {ds} {est} --clip-disp inf", 2, "--clip-disp", "no clip"),
    ("eval {ds} {est} --clip-disp 0", 2, "--clip-disp"),
    ("eval {ds} {est} --frame -1", 2, "--frame must be an integer >= 0, got -1"),
    ("eval {ds} {est} --frame x", 2, "--frame", "'x'"),
    ("eval {ds} {est} --frame 99", 2, "--frame 99", "--frame 0..0"),
    ("eval {ds} {est} --error-limit nan", 2, "--error-limit"),
    ("eval {ds} {est} --error-limit 0", 2, "--error-limit"),
    ("eval {ds} {est} --thresholds nan", 2, "--thresholds", "finite"),
    ("eval {ds} {est} --thresholds -1,2", 2, "--thresholds", "'-1,2'"),
    ("eval {ds} {est} --thresholds ,", 2, "--thresholds"),
    ("eval {ds} {est} --region nope", 2, "--region", "invalid choice"),
    ("eval {ds} {est} --json /sys/m.json", 1, "--json /sys/m.json", "permission denied"),
    ("eval {ds} {est} --json /proc/m.json", 1, "--json /proc/m.json", "cannot create files"),
    ("eval {ds} {est} --json {file}/m.json", 2, "--json", "is a file, not a folder"),
    ("eval {ds} {est} --json {ds}", 2, "--json", "is a folder", "metrics.json"),
    ("eval {ds} {est} --error-map {ds}", 2, "--error-map", "is a folder"),
    ("eval {ds} {garbage}", 2, "garbage.pfm"),
    ("eval {ds} {empty}", 2, "empty.pfm"),
    ("eval {ds} {ds}", 2, "is a folder", "disparity PFM"),
    ("eval {ds} {out}.pfm", 2, "no such disparity PFM file"),
    ("eval {ds} {small}", 2, "23x16", "24x16"),
    ("eval {ds} /proc/self/mem", 1, "/proc/self/mem", "cannot read", "input/output error",
     "pass another file"),
    ("eval {file} {est}", 2, "is a file", "dataset folder"),
    ("eval {out}/nowhere {est}", 2, "no such dataset folder"),
    ("eval {emptydir} {est}", 2, "emptydir"),
    ("eval {ds}", 2, "estimate"),
    # ------------------------------------------------------------------------ reproduce
    ("reproduce --out {out} --seed -1", 2, "--seed must be an integer >= 0, got -1"),
    ("reproduce --out {out} --scale nan", 2, "--scale", "got nan"),
    ("reproduce --out {out} --scale 0", 2, "--scale"),
    ("reproduce --out {out} --scale 1e6", 2, "--scale 1e+06", "pass a scale of at most 32"),
    ("reproduce --out {out} --trials 1", 2, "--trials 1 is too few", "--trials 2"),
    ("reproduce --out {out} --trials 0", 2, "--trials", ">= 1"),
    ("reproduce --out {out} --trials nan", 2, "--trials", "'nan'"),
    ("reproduce --out {out} --frames 0", 2, "--frames"),
    ("reproduce --out {out} --frames 100000", 2, "--frames 100000", "GiB", "fewer --frames"),
    ("reproduce --out {out} --frames 100000 --scale 0.25", 2, "--frames 100000", "160x120"),
    ("reproduce --out {out} --wt 1-3", 2, "--wt 1-3 lacks w_t = 5, 6, 7", "--wt 1-7"),
    ("reproduce --out {out} --wt 0-7", 2, "--wt", ">= 1"),
    ("reproduce --out {out} --wt 1-100000", 2, "--wt 1-100000", "GiB"),
    ("reproduce --out {file} --scale 0.25", 2, "--out", "is a file"),
    ("reproduce --out {file}/x --scale 0.25", 2, "--out", "is a file, not a folder"),
    ("reproduce --out /sys/results --scale 0.25", 1, "--out /sys/results",
     "cannot create files"),
    ("reproduce --out {out} --scale 0.25 --scene nope", 2, "--scene nope", "unknown scene"),
    ("reproduce --out {out} --scale 0.25 --scene table-moving", 2, "--scene", "moves"),
    ("reproduce --out {out} --scale 0.25 --dynamic-scene table", 2, "--dynamic-scene",
     "does not move"),
    ("reproduce --out {out} --bogus", 2, "unrecognized arguments: --bogus"),
    # ------------------------------------------- magnitudes that are typos (refused up front)
    ("render wall --pattern snb --scale 0.25 --baseline 1e9 --out {out}", 2, "--baseline",
     "<= 100 metres"),
    ("render wall --pattern snb --scale 0.25 --projector-offset 1e9,0,0 --out {out}", 2,
     "--projector-offset", "<= 100"),
    ("render wall --pattern snb --scale 0.25 --projector-roll-deg 1e300 --out {out}", 2,
     "--projector-roll-deg", "-360 to 360"),
    ("render wall --pattern snb --scale 0.25 --exposure 0 --out {out}", 2, "--exposure",
     "> 0"),
    ("render wall --pattern dots --stripe-px 9 --scale 0.25 --out {out}", 2,
     "--stripe-px does not apply to pattern dots"),
    ("render wall --pattern snb --band-px 3 --scale 0.25 --out {out}", 2,
     "--band-px does not apply to pattern snb"),
    ("match {ds} --engine fake --pfm {out}.pfm --max-disp 1", 2, "one disparity",
     "--max-disp 2"),
    ("eval {ds} {est} --thresholds 1,,2", 2, "--thresholds", "'1,,2'"),
    ("eval {ds} {fifo}", 2, "not a regular file"),
    ("eval {ds} {passwd}", 2, "not a PFM file", "a text file"),
    ("sweep {sweepfile} --out {out} --scheduler not_a_url", 2, "not a scheduler address"),
    ("compare {nested} {nested}", 2, "nested too deeply"),
    ("compare {v99} {v99}", 2, "results format 99"),
    # a whole file that is not what was asked for is named by its kind, never quoted
    ("render {passwd} --pattern snb --scale 0.25 --out {out}", 2, "plain text of 31 characters"),
    ("sweep {passwd} --out {out}", 2, "plain text of 31 characters"),
    ("eval --pairs {passwd}", 2, "got one field"),
    ("render wall --pattern snb --stripe-px 1000000000 --scale 0.25 --out {out}", 2,
     "wider than the 256-px projector image", "pass at most 256"),
]


@pytest.mark.parametrize("argv, status, texts", [(c[0], c[1], c[2:]) for c in CASES],
                         ids=[c[0].replace("{", "").replace("}", "") for c in CASES])
def test_bad_input_gives_one_line_and_its_status(argv, status, texts, inputs, tmp_path,
                                                 fake_engine, capsys):
    paths = {name: str(p) for name, p in inputs.items()}
    args = [part.format(out=tmp_path / "out", **paths) for part in argv.split()]
    got, lines = run_cli(args, capsys)
    assert_one_error_line(lines, args[0], got, status, *texts)
    assert not fake_engine, "the engine ran"
    assert "root:x" not in "\n".join(lines)  # no file's contents in a message


@pytest.mark.parametrize("argv, texts", [
    ("cache clean --max-size 1e400GB", ("--max-size must be a finite size",)),
    ("lab sweep window {ds} --name ../../escaped --out {out}", ("--name", "without folders")),
])
def test_sizes_no_disk_can_hold_and_names_out_of_out_are_refused(argv, texts, inputs,
                                                                 tmp_path, capsys):
    """An infinite cache size, a file name that climbs out of --out: one line, exit 2, nothing
    written (a PSF wider than the image: tests/test_optics.py)."""
    from experiments.cli import main

    paths = {name: str(p) for name, p in inputs.items()}
    args = [part.format(out=tmp_path / "out", **paths) for part in argv.split()]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(t in err[0] for t in texts), err
    assert not (tmp_path / "out").exists() and not (tmp_path.parent / "escaped.csv").exists()


# ---------------------------------------------------------------------- failing environments

def _raise(exc):
    def raiser(*args, **kwargs):
        raise exc
    return raiser


def _full_disk(monkeypatch):
    """Writes fail as on a full disk: at the flush to disk, after the file was opened."""
    monkeypatch.setattr(os, "fsync", _raise(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))))


def test_full_disk_while_writing_json(inputs, tmp_path, monkeypatch, capsys):
    _full_disk(monkeypatch)
    status, lines = run_cli(["eval", inputs["ds"], inputs["est"], "--json",
                             tmp_path / "m.json"], capsys)
    assert_one_error_line(lines, "eval", status, 1, f"--json {tmp_path / 'm.json'}",
                          "no space left", "free some space")
    assert list(tmp_path.iterdir()) == []  # the temporary file went with the failure


def test_full_disk_while_writing_the_disparity(inputs, tmp_path, fake_engine, monkeypatch,
                                               capsys):
    _full_disk(monkeypatch)
    status, lines = run_cli(["match", inputs["ds"], "--engine", "fake", "--pfm",
                             tmp_path / "d.pfm"], capsys)
    assert_one_error_line(lines, "match", status, 1, "--pfm", "no space left")
    assert list(tmp_path.iterdir()) == []


def test_full_disk_while_writing_a_dataset(tmp_path, monkeypatch, capsys):
    import sim.dataset
    import sim.render

    monkeypatch.setattr(sim.render, "render_capture", lambda *a, **k: object())
    monkeypatch.setattr(sim.dataset, "write_dataset",
                        _raise(OSError(errno.ENOSPC, "No space left on device")))
    status, lines = run_cli(["render", "wall", "--pattern", "snb", "--scale", "0.25",
                             "--quiet", "--out", tmp_path / "ds"], capsys)
    assert_one_error_line(lines, "render", status, 1, f"--out {tmp_path / 'ds'}",
                          "no space left")


@pytest.mark.parametrize("code, text", [(errno.EROFS, "read-only file system"),
                                        (errno.EACCES, "permission denied")])
def test_unwritable_folder(code, text, inputs, tmp_path, monkeypatch, capsys):
    """A read-only mount or a folder without write permission (as root, which permission bits
    do not stop, simulated where the file would be created)."""
    monkeypatch.setattr(tempfile, "mkstemp", _raise(OSError(code, os.strerror(code))))
    status, lines = run_cli(["eval", inputs["ds"], inputs["est"], "--json",
                             tmp_path / "m.json"], capsys)
    assert_one_error_line(lines, "eval", status, 1, "--json", "cannot create files", text)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0o555 folder")
def test_read_only_folder_for_real(inputs, tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        status, lines = run_cli(["eval", inputs["ds"], inputs["est"], "--json",
                                 folder / "m.json"], capsys)
    finally:
        folder.chmod(0o755)
    assert_one_error_line(lines, "eval", status, 1, "permission denied")


@pytest.mark.parametrize("exc, status, text", [
    (PermissionError(errno.EACCES, "Permission denied"), 1, "pass a file you may read"),
    (OSError(errno.EIO, "Input/output error"), 1, "input/output error"),
    (IsADirectoryError(errno.EISDIR, "Is a directory"), 2, "pass a file path"),
])
def test_unreadable_estimate(exc, status, text, inputs, monkeypatch, capsys):
    import sim.io

    monkeypatch.setattr(sim.io, "read_pfm", _raise(exc))
    got, lines = run_cli(["eval", inputs["ds"], inputs["est"]], capsys)
    assert_one_error_line(lines, "eval", got, status, str(inputs["est"]), "cannot read", text)


# --------------------------------------------------------------------- Ctrl-C, memory, pipes

def test_ctrl_c_while_matching(inputs, tmp_path, monkeypatch, capsys):
    from stereo.engines import Engine

    monkeypatch.setitem(stereo.ENGINES, "fake", Engine(
        "fake", _raise(KeyboardInterrupt()), lambda left, right, max_disp: None, "stand-in"))
    status, lines = run_cli(["match", inputs["ds"], "--engine", "fake", "--pfm",
                             tmp_path / "d.pfm"], capsys)
    assert_one_error_line(lines, "match", status, 130,
                          "interrupted; nothing half-written was left")
    assert list(tmp_path.iterdir()) == []


def _kernel_interrupted(*args, **kwargs):
    """What numba's dispatcher raises when Ctrl-C arrives inside a compiled kernel."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        raise SystemError("CPUDispatcher(<function _sgm_kernel>) returned a result with an "
                          "exception set") from None


def test_ctrl_c_inside_a_kernel_is_an_interrupt(inputs, tmp_path, monkeypatch, capsys):
    """The dispatcher's SystemError (its context the KeyboardInterrupt) is Ctrl-C: exit 130
    and one line in a command, and it stops a sweep's point instead of failing it."""
    from experiments.harness import executors
    from experiments.harness.interrupts import is_interrupt
    from experiments.harness.plan import Point
    from stereo.engines import Engine

    monkeypatch.setitem(stereo.ENGINES, "fake", Engine(
        "fake", _kernel_interrupted, lambda left, right, max_disp: None, "stand-in"))
    status, lines = run_cli(["match", inputs["ds"], "--engine", "fake", "--pfm",
                             tmp_path / "d.pfm"], capsys)
    assert_one_error_line(lines, "match", status, 130, "interrupted")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(SystemError) as info:
        _kernel_interrupted()
    assert is_interrupt(info.value) and not is_interrupt(SystemError("a real bug"))
    point = Point(index=0, key="k", params={"scene": "wall"})
    with pytest.raises(KeyboardInterrupt):
        executors.execute_point(_kernel_interrupted, point)
    row = executors.execute_point(_raise(SystemError("a real bug")), point)
    assert row["status"] == "error" and "a real bug" in row["error"]


def test_ctrl_c_while_writing_pattern_planes(tmp_path, monkeypatch, capsys):
    """Planes are written one by one: the line says the folder may be incomplete."""
    from experiments.cli import patterns

    written = []
    real = patterns.write_png

    def write_then_stop(path, image):
        if written:
            raise KeyboardInterrupt
        written.append(path)
        return real(path, image)

    monkeypatch.setattr(patterns, "write_png", write_then_stop)
    status, lines = run_cli(["patterns", "gray", "--width", "64", "--height", "4", "--out",
                             tmp_path / "p"], capsys)
    assert_one_error_line(lines, "patterns", status, 130, f"--out {tmp_path / 'p'}",
                          "may be incomplete", "run the command again")


@pytest.mark.parametrize("command", [
    ["eval", "{ds}", "{est}"],
    ["render", "wall", "--pattern", "snb", "--scale", "0.25", "--out", "{out}"],
    ["reproduce", "--scale", "0.25", "--out", "{out}"],
])
def test_ctrl_c_elsewhere(command, inputs, tmp_path, monkeypatch, capsys):
    import experiments.evaluation.metrics
    import experiments.paper.reproduce
    import sim.render

    for module, name in ((experiments.evaluation.metrics, "evaluate_disparity"),
                         (sim.render, "render_capture"), (experiments.paper.reproduce, "check_inputs")):
        monkeypatch.setattr(module, name, _raise(KeyboardInterrupt()))
    paths = {name: str(p) for name, p in inputs.items()}
    status, lines = run_cli([a.format(out=tmp_path / "out", **paths) for a in command], capsys)
    assert_one_error_line(lines, command[0], status, 130, "interrupted", "half-written")
    assert not (tmp_path / "out").exists()


def _allocate_too_much(*args, **kwargs):
    return np.empty((2**30, 2**20), np.float32)  # 4 PiB: refused by the allocator at once


@pytest.mark.parametrize("command, target, hint", [
    (["eval", "{ds}", "{est}"], "experiments.evaluation.metrics.evaluate_disparity", "smaller"),
    (["render", "wall", "--pattern", "snb", "--scale", "0.25", "--out", "{out}"],
     "sim.render.render_capture", "--scale"),
])
def test_out_of_memory(command, target, hint, inputs, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(target, _allocate_too_much)
    paths = {name: str(p) for name, p in inputs.items()}
    status, lines = run_cli([a.format(out=tmp_path / "out", **paths) for a in command], capsys)
    assert_one_error_line(lines, command[0], status, 1, "out of memory", "Unable to allocate",
                          "PiB", hint)


class _ClosedPipe:
    """A stdout whose reader went away."""

    def write(self, text):
        raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    def flush(self):
        pass


def test_closed_pipe_stops_quietly(inputs, capsys, monkeypatch):
    capsys.readouterr()
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["eval", str(inputs["ds"]), str(inputs["est"]), "--print-json"]) == 141
    monkeypatch.undo()
    assert capsys.readouterr().err == ""


def test_closed_pipe_of_a_real_process(inputs):
    """``activestereo eval ... | head`` with the reader gone before the output: quiet, 141."""
    proc = subprocess.Popen([sys.executable, "-m", "experiments.cli", "eval", str(inputs["ds"]),
                             str(inputs["est"]), "--print-json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == ""
