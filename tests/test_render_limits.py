"""The renderer refuses sizes it cannot hold (spp, blur, frames) before any work."""

import time

import numpy as np
import pytest

import scenes
from sim.render import RenderSettings, render_capture, render_clean
from sim.render.pattern_input import blurred
from sim.rig import Rig


@pytest.fixture(autouse=True)
def _default_limit(monkeypatch):
    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB", raising=False)


def test_spp_is_bounded_by_the_image_size(monkeypatch):
    full, quarter = Rig.default(), Rig.default(0.25)
    with pytest.raises(ValueError, match=r"^RenderSettings\.spp \(--spp\) = 100000000 samples per "
                       r"pixel at 640 x 480 px \(both views, every sample traced\) needs "
                       r"5\.49e\+06 GiB, more than the "):
        RenderSettings(spp=100_000_000).check_for(full)
    RenderSettings(spp=16).check_for(full)
    RenderSettings(spp=256).check_for(quarter)  # 16 x fewer pixels
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.5")  # 9.1 x 96 bytes x 2 x 640 x 480
    RenderSettings(spp=16).check_for(full)  # most scenes trace a tenth of the samples
    with pytest.raises(ValueError, match=r"pass spp <= 16 \(or raise ACTIVESTEREO_MEMORY_LIMIT_GB"):
        RenderSettings(spp=25).check_for(full)
    RenderSettings(spp=144).check_for(quarter)  # 144 x 96 bytes x 2 x 160 x 120 = 506 MiB
    with pytest.raises(ValueError, match=r"needs 594\.14 MiB, more than the 512\.00 MiB allowed; "
                       r"pass spp <= 144 \("):
        RenderSettings(spp=169).check_for(quarter)
    RenderSettings(spp=4).check_for(Rig.default(4))  # 2560 x 1920: the default spp still renders


def test_blur_wider_than_the_projector_is_refused():
    rig = Rig.default(0.25)  # a 256 x 192 projector
    RenderSettings(projector_blur=256).check_for(rig)
    with pytest.raises(ValueError, match=r"^RenderSettings\.projector_blur \(--blur\) = 1e\+09 "
                       r"projector px is wider than the 256 x 192 projector .* pass at most 256$"):
        RenderSettings(projector_blur=1e9).check_for(rig)
    pats = np.zeros((1, 12, 20), np.float32)
    assert blurred(pats, 0.0) is pats and blurred(pats, 20.0).shape == pats.shape
    with pytest.raises(ValueError, match="wider than the 20 x 12 patterns; pass at most 20"):
        blurred(pats, 21.0)


def test_renders_refuse_before_any_work():
    scene, rig = scenes.load_scene("wall"), Rig.default(0.25)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"spp \(--spp\) = 100000000"):
        render_clean(scene, rig, None, settings=RenderSettings(spp=100_000_000))
    with pytest.raises(ValueError, match=r"projector_blur \(--blur\)"):
        render_capture(scene, rig, None, settings=RenderSettings(projector_blur=1e9),
                       cache=False)
    with pytest.raises(ValueError, match=r"a capture of 1000000 frames of 160 x 120 px needs "
                       r"\d+\.\d\d GiB, more than the .*\(--frames\)"):
        render_capture(scene, rig, None, n_frames=1_000_000, cache=False)
    assert time.perf_counter() - t0 < 1.0  # no Mitsuba scene was built
