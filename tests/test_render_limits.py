"""The renderer refuses sizes it cannot hold (spp, blur, frames) before any work."""


import numpy as np
import pytest

import scenes
from sim.geometry import Rig
from sim.render import RenderSettings, render_capture, render_clean
from sim.render.pattern_input import blurred


@pytest.fixture(autouse=True)
def _default_limit(monkeypatch):
    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB", raising=False)


def test_spp_is_bounded_by_the_image_size(monkeypatch):
    """Up front: what every pixel may hold (16 bytes a sub-sample, both views)."""
    full, quarter = Rig.default(), Rig.default(0.25)
    with pytest.raises(ValueError, match=r"^RenderSettings\.spp \(--spp\) = 100000000 samples per "
                       r"pixel at 640 x 480 px \(both views\) needs 9\.16e\+05 GiB, more than "
                       r"the 2\.00 GiB allowed; pass spp <= 196 "):
        RenderSettings(spp=100_000_000).check_for(full)
    RenderSettings(spp=49).check_for(full)  # 49 x 16 bytes x 2 x 640 x 480 = 459 MiB
    RenderSettings(spp=4).check_for(Rig.default(4))  # 2560 x 1920: the default spp renders
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.5")
    RenderSettings(spp=529).check_for(quarter)  # 529 x 16 x 2 x 160 x 120 = 310 MiB
    with pytest.raises(ValueError, match=r"pass spp <= 841 \("):
        RenderSettings(spp=900).check_for(quarter)


def test_traced_samples_are_bounded_once_their_count_is_known(monkeypatch):
    """Once the pixel classes are known: the traced sub-samples (104 bytes each, both views)."""
    from sim.render.settings import check_traced_samples

    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.5")
    check_traced_samples(16, 30_000, (480, 640))  # a scene with few edges: 95 MiB
    with pytest.raises(ValueError, match=r"^RenderSettings\.spp \(--spp\) = 16 samples per "
                       r"pixel, traced at 307200 of the 640 x 480 px of each view .* needs "
                       r"975\.00 MiB, more than the 512\.00 MiB allowed; pass spp <= 4 "):
        check_traced_samples(16, 307_200, (480, 640))  # every pixel traced: 975 MiB
    # a textured scene traces every sample: refused where an untextured one renders
    rig = Rig.default(0.25)
    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB")
    wall, textured = scenes.load_scene("wall"), scenes.load_scene("wall-textured")
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.05")  # 51.2 MiB
    settings = RenderSettings(spp=36)  # 36 x 104 x 2 x 19200 = 137 MiB if all traced
    render_clean(wall, rig, None, settings=settings)
    with pytest.raises(ValueError, match=r"traced at 19200 of the 160 x 120 px"):
        render_clean(textured, rig, None, settings=settings)


def test_blur_wider_than_the_projector_is_refused():
    rig = Rig.default(0.25)  # a 256 x 192 projector
    RenderSettings(projector_blur=256).check_for(rig)
    with pytest.raises(ValueError, match=r"^RenderSettings\.projector_blur \(--projector-psf with "
                       r"--optics sharp\) = 1e\+09 "
                       r"projector px is wider than the 256 x 192 projector .* pass at most 256$"):
        RenderSettings(projector_blur=1e9).check_for(rig)
    pats = np.zeros((1, 12, 20), np.float32)
    assert blurred(pats, 0.0) is pats and blurred(pats, 20.0).shape == pats.shape
    with pytest.raises(ValueError, match="wider than the 20 x 12 patterns; pass at most 20"):
        blurred(pats, 21.0)


def test_renders_refuse_before_any_work(monkeypatch):
    import sim.render.mitsuba_scene as mitsuba_scene

    def no_scene(*args, **kwargs):
        raise AssertionError("a Mitsuba scene was built before the refusal")

    monkeypatch.setattr(mitsuba_scene.MitsubaScene, "__init__", no_scene)
    scene, rig = scenes.load_scene("wall"), Rig.default(0.25)
    with pytest.raises(ValueError, match=r"spp \(--spp\) = 100000000"):
        render_clean(scene, rig, None, settings=RenderSettings(spp=100_000_000))
    with pytest.raises(ValueError, match=r"projector_blur \(--projector-psf"):
        render_capture(scene, rig, None, settings=RenderSettings(projector_blur=1e9),
                       cache=False)
    with pytest.raises(ValueError, match=r"a capture of 1000000 frames of 160 x 120 px needs "
                       r"\d+\.\d\d GiB, more than the .*\(--frames\)"):
        render_capture(scene, rig, None, n_frames=1_000_000, cache=False)


def test_a_refusal_just_above_the_limit_shows_the_bytes():
    from scenes.limits import check_memory

    check_memory(2**31, "a block", "pass less")  # exactly the default 2 GiB fits
    with pytest.raises(ValueError, match=r"^a block needs 2147483653 bytes, more than the "
                       r"2147483648 bytes allowed; pass less"):
        check_memory(2**31 + 5, "a block", "pass less")


def test_a_render_bigger_than_the_available_memory_is_refused_before_work(monkeypatch):
    """The whole render's estimated peak (measured model: 350 MB + (280 + 215 x frames) bytes
    per camera pixel) is held to the available memory before anything is traced."""
    import scenes.limits
    from scenes import load_scene
    from sim.patterns import pattern_set
    from sim.render.frames import render_peak_bytes

    rig = Rig.default(0.25)
    pats = pattern_set("snb", width=rig.projector.width, height=rig.projector.height)
    need = render_peak_bytes(3, rig.left.height, rig.left.width)
    assert need == pytest.approx(350e6 + 160 * 120 * (280 + 215 * 3))
    monkeypatch.setattr(scenes.limits, "_available_memory", lambda: need - 1)

    def traced(*_a, **_k):
        raise AssertionError("traced before the memory check")

    monkeypatch.setattr("sim.render.renderer.trace_views", traced)
    with pytest.raises(ValueError, match=r"a render of 3 frames of 160 x 120 px needs about "
                                         r"[0-9.]+ MiB at its peak, more than the [0-9.]+ MiB of "
                                         r"memory available; pass a smaller --scale"):
        render_capture(load_scene("wall"), rig, pats, cache=False)
    monkeypatch.setattr(scenes.limits, "_available_memory", lambda: need + 1)
    with pytest.raises(AssertionError, match="traced before"):
        render_capture(load_scene("wall"), rig, pats, cache=False)


@pytest.mark.parametrize("options, device, option", [
    (["--focus-m", "0.01"], "projector", "--projector-f-number"),
    (["--camera-f-number", "0.001", "--projector-f-number", "100", "--focus-m", "0.01"],
     "camera", "--camera-f-number"),
])
def test_a_defocus_wider_than_the_image_is_refused_before_its_kernels(options, device, option,
                                                                       tmp_path, capsys):
    """Focused at 1 cm, the projector's circle of confusion on a wall at 1.5 m is about 1300
    projector px (its disk kernel would have taken 8 GB, at f/0.001 petabytes): one line,
    exit 2, after the ground truth is traced and before any blur."""
    from experiments.cli import main

    status = main(["render", "wall", "--pattern", "snb", "--scale", "0.25", "--no-cache",
                   "--out", str(tmp_path / "out"), *options])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert status == 2, err
    assert f"the {device}'s circle of confusion reaches" in err and option in err, err
    assert "wider than its" in err and "--focus-m" in err
    assert not (tmp_path / "out").exists()


def test_the_disk_kernel_counts_one_row_of_sub_samples_at_a_time():
    """The same kernel as counting every sub-sample of the (k sub)^2 grid at once, in
    memory k^2 sub."""
    import math

    from sim.render.lens import disk_kernel

    def all_at_once(diameter, sub):
        r = 0.5 * diameter
        half = int(math.ceil(r + 0.5))
        o = (np.arange(sub) + 0.5) / sub - 0.5
        x = (np.arange(-half, half + 1)[:, None] + o[None, :]).reshape(-1)
        inside = (x[:, None] ** 2 + x[None, :] ** 2 <= r * r).astype(np.float64)
        if r * sub < 0.5 or not inside.any():  # smaller than the sub-samples resolve
            return np.ones((1, 1), np.float32)
        n = 2 * half + 1
        k = inside.reshape(n, sub, n, sub).sum(axis=(1, 3))
        return (k / k.sum()).astype(np.float32)

    for diameter in (0.1, 0.7, 1.0, 2.5, 7.0, 12.3, 40.0):
        for sub in (4, 16):
            np.testing.assert_array_equal(disk_kernel(diameter, sub), all_at_once(diameter, sub))


def test_a_render_past_the_limit_of_one_operation_says_its_estimate(monkeypatch, capsys):
    """A whole render that fits in the memory available but needs more than one operation may
    take runs, with one note naming its estimated peak."""
    from scenes import limits

    monkeypatch.setattr(limits, "_configured_limit", lambda: 1e9)
    monkeypatch.setattr(limits, "_available_memory", lambda: 8e9)
    limits.check_available_memory(3e9, "a render of 3 frames", "pass a smaller --scale")
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["note: a render of 3 frames needs about 2.79 GiB at its peak (more than the "
                   "953.67 MiB one operation may take; 7.45 GiB available)"], err
    limits.check_available_memory(0.5e9, "a small render", "-")
    assert not capsys.readouterr().err
    with pytest.raises(ValueError, match="more than the 7.45 GiB of memory available"):
        limits.check_available_memory(9e9, "a huge render", "pass a smaller --scale")
