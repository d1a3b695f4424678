"""Sensor model: determinism, quantisation, saturation, noise statistics, defaults."""

import numpy as np
import pytest

from sim.sensor import SensorModel, apply_sensor, expected_dn, noise_variance


def test_same_seed_same_bytes_different_seed_differs():
    rng = np.random.default_rng(5)
    rad = rng.uniform(0, 0.4, (3, 40, 50)).astype(np.float32)
    amb = rng.uniform(0, 0.8, (40, 50)).astype(np.float32)
    a = apply_sensor(rad, amb, SensorModel(), seed=7)
    b = apply_sensor(rad, amb, SensorModel(), seed=7)
    c = apply_sensor(rad, amb, SensorModel(), seed=8)
    assert a.dtype == np.uint8 and a.shape == rad.shape
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_quantisation_and_saturation_without_noise():
    model = SensorModel(exposure=100.0, ambient=0.0, noise=False)
    rad = np.array([[0.0, 0.0149, 0.0151, 1.004, 2.549, 2.551, 50.0]], np.float32)
    out = apply_sensor(rad, None, model)
    # round(100 * r), clipped to 0..255
    np.testing.assert_array_equal(out[0], [0, 1, 2, 100, 255, 255, 255])


def test_gain_and_bit_depth():
    model = SensorModel(exposure=100.0, ambient=0.0, gain=2.0, bits=10, noise=False)
    out = apply_sensor(np.array([[1.0, 4.0, 9.0]], np.float32), None, model)
    assert out.dtype == np.uint16
    np.testing.assert_array_equal(out[0], [200, 800, 1023])


@pytest.mark.parametrize("signal", [0.02, 0.3])
def test_noise_matches_poisson_plus_read_model(signal):
    model = SensorModel(exposure=500.0, ambient=20.0, electrons_per_dn=4.0, read_noise=1.5)
    rad = np.full((20, 100, 100), signal, np.float32)  # 20 realisations of a flat field
    amb = np.full((100, 100), 0.5, np.float32)
    out = apply_sensor(rad, amb, model, seed=1).astype(np.float64)
    mean = 500 * signal + 20 * 0.5
    var = mean / 4.0 + 1.5 ** 2 + 1 / 12  # photon + read + quantisation
    assert out.mean() == pytest.approx(mean, abs=0.05)
    assert out.var() == pytest.approx(var, rel=0.03)
    np.testing.assert_allclose(noise_variance(rad[:1], amb, model), var - 1 / 12)
    np.testing.assert_allclose(expected_dn(rad[:1], amb, model), mean, rtol=1e-6)


def test_defaults_fade_with_depth_and_albedo():
    """Default exposure: bright stripes on a 0.8-albedo wall at 1.5 m near 150-220 DN, dark
    stripes at the ambient level, a 0.15-albedo object at 2.5 m still above ambient."""
    m = SensorModel()
    # radiance of a white projector pixel on a fronto-parallel wall: albedo / z**2
    bright = expected_dn(np.float32(0.8 / 1.5 ** 2)[None, None], np.float32(0.8)[None, None], m)
    dark = expected_dn(np.zeros((1, 1), np.float32), np.float32(0.8)[None, None], m)
    assert 150 <= bright[0, 0] <= 220
    assert 10 <= dark[0, 0] <= 20
    faint = expected_dn(np.float32(0.15 / 2.5 ** 2)[None, None], np.float32(0.15)[None, None], m)
    faint_dark = expected_dn(np.zeros((1, 1), np.float32), np.float32(0.15)[None, None], m)
    contrast = faint[0, 0] - faint_dark[0, 0]
    noise = np.sqrt(noise_variance(np.float32(0.15 / 2.5 ** 2)[None, None],
                                   np.float32(0.15)[None, None], m))[0, 0]
    assert 3 * noise < contrast < 0.2 * (bright[0, 0] - dark[0, 0])


def test_bad_input():
    with pytest.raises(ValueError):
        SensorModel(gain=0)
    with pytest.raises(ValueError):
        SensorModel(bits=17)
    with pytest.raises(ValueError):
        apply_sensor(np.full((4, 4), -1.0), None)
    with pytest.raises(ValueError):
        apply_sensor(np.zeros((4, 4)), np.zeros((3, 3)))


def _sensor_as_written_first(rad, amb, model, seed):
    """apply_sensor's arithmetic as first written (no in-place steps), the reference its
    leaner version must match byte for byte."""
    rng = np.random.default_rng(seed)
    signal = model.exposure * rad.astype(np.float64) + model.ambient * amb
    if model.noise:
        dn = rng.poisson(signal * model.electrons_per_dn) / model.electrons_per_dn
        if model.read_noise > 0:
            dn = dn + rng.normal(0.0, model.read_noise, size=dn.shape)
    else:
        dn = np.broadcast_to(signal, rad.shape)
    return np.clip(np.rint(model.gain * dn), 0, model.max_dn).astype(model.dtype)


@pytest.mark.parametrize("model", [SensorModel(), SensorModel(noise=False),
                                   SensorModel(gain=2.5, bits=12, read_noise=0.0),
                                   SensorModel(exposure=3000.0, ambient=40.0, gain=0.7)])
def test_in_place_sensor_gives_the_same_bytes_in_less_memory(model):
    import tracemalloc

    rng = np.random.default_rng(3)
    rad = rng.uniform(0, 0.5, (3, 120, 160)).astype(np.float32)
    amb = rng.uniform(0, 1, (120, 160)).astype(np.float32)
    expected = _sensor_as_written_first(rad, amb, model, [4, 1])
    tracemalloc.start()
    out = apply_sensor(rad, amb, model, seed=[4, 1])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert out.dtype == expected.dtype and out.tobytes() == expected.tobytes()
    assert peak < 20 * rad.size  # two float64 arrays and the output (the first took 40)


def test_frame_stacks_beyond_the_memory_limit_are_refused(monkeypatch):
    from sim.sensor import check_frames_memory

    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB", raising=False)
    with pytest.raises(ValueError, match=r"a capture of 10000 frames of 640 x 480 px needs "
                       r"80\.11 GiB, more than the .*; pass fewer frames \(--frames\)"):
        check_frames_memory(10000, 480, 640)
    check_frames_memory(13, 480, 640)
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.001")
    with pytest.raises(ValueError, match=r"the sensor model on 4 x 200 x 300 px needs 4\.12 MiB"):
        apply_sensor(np.zeros((4, 200, 300), np.float32))


def test_a_frames_noise_depends_on_the_seed_and_the_frame_alone():
    """Issue 24: the first frame of a seven-frame capture is the one-frame capture of the
    same scene (and frame 3 of seven the fourth of four), bit for bit; frames and views draw
    different noise."""
    from scenes import load_scene
    from sim.geometry import Rig
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_capture

    rig = Rig.default(0.25)
    pats = pattern_set("snb", width=rig.projector.width, height=rig.projector.height)
    scene = load_scene("table")
    settings = RenderSettings(optics=None)
    one, four, seven = (render_capture(scene, rig, pats, n_frames=n, seed=5, settings=settings)
                        for n in (1, 4, 7))
    assert np.array_equal(one.left[0], seven.left[0])
    assert np.array_equal(one.right[0], seven.right[0])
    assert np.array_equal(four.left[3], seven.left[3])
    # frames 0 and 3 see the same pattern (3 patterns): only their noise differs
    assert np.array_equal(seven.radiance_left[0], seven.radiance_left[3])
    assert not np.array_equal(seven.left[0], seven.left[3])
    assert not np.array_equal(seven.left[0], seven.right[0])
    redrawn = seven.redraw(seed=5)
    assert np.array_equal(redrawn.left, seven.left)
