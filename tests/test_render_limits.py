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
