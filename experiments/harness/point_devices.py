"""The devices of a point (:mod:`experiments.harness.parameters`): its rig (the default rig of
``scale``, ``baseline``, ``projector_offset`` and ``projector_roll_deg``, or the ``rig`` it
names: a sensor preset or a rig file), its sensor and its lenses, each with the point's own
settings put in."""

from __future__ import annotations

import os

__all__ = ["rig_of", "sensor_of", "optics_of", "load_checked_preset", "fill_device_defaults",
           "DEFAULT_RIG_PARAMETERS", "device_sensor"]

#: the parameters of the default rig, which a point's ``rig`` replaces
DEFAULT_RIG_PARAMETERS = ("scale", "baseline", "projector_offset", "projector_roll_deg")


def load_checked_preset(spec: str):
    """:func:`sim.presets.load_preset`, and its ``engine`` a registered engine (sim cannot
    know the engines): PresetError naming the file otherwise."""
    from experiments.harness.engines import resolve_engine
    from sim.presets import PresetError, load_preset

    preset = load_preset(spec)
    try:
        resolve_engine(preset.engine)
    except ValueError:
        import stereo

        raise PresetError(f"preset file {preset.path}: engine {preset.engine!r} is not a "
                          f"registered engine; write one of {', '.join(stereo.ENGINES)}") \
            from None
    return preset


def rig_of(p: dict):
    """(Rig, Preset or None) of the point ``p``: its ``rig`` (a preset, a rig file), else
    the default rig of scale, baseline, projector_offset and projector_roll_deg. ValueError
    "rig: ..." (one line) for one that does not load."""
    from sim.geometry import Rig
    from sim.presets import is_preset

    if p["rig"] is None:
        return Rig.default(p["scale"], baseline=p["baseline"],
                           projector_offset=tuple(p["projector_offset"]),
                           projector_roll_deg=p["projector_roll_deg"]), None
    try:
        if is_preset(p["rig"]):
            preset = load_checked_preset(p["rig"])
            return preset.rig, preset
        if not os.path.isfile(p["rig"]):
            raise ValueError(f"no rig file {p['rig']!r}; pass a rig YAML file or "
                             "preset:NAME (activestereo presets lists them)")
        return Rig.from_opencv_yaml(p["rig"]), None
    except ValueError as exc:
        raise ValueError(f"rig: {exc}") from None


def device_sensor(preset, *, noise: bool, ambient=None, exposure=None):
    """The :class:`sim.sensor.SensorModel` of ``preset`` (None: the default sensor) with
    ``noise`` (off also turns a noisy preset's off) and the ``ambient`` and ``exposure``
    given (None keeps the sensor's): a point's and ``render``'s alike."""
    from dataclasses import replace

    from sim.sensor import SensorModel

    sensor = SensorModel() if preset is None else preset.sensor
    given = {k: v for k, v in (("ambient", ambient), ("exposure", exposure)) if v is not None}
    return replace(sensor, noise=sensor.noise and noise, **given)


def sensor_of(p: dict):
    """The :class:`sim.sensor.SensorModel` of the rendered point ``p``: the preset's (or the
    default) sensor with the point's noise, ambient and exposure put in."""
    return device_sensor(rig_of(p)[1], noise=p["noise"], ambient=p["ambient"],
                         exposure=p["exposure"])


def optics_of(p: dict):
    """The :class:`sim.render.lens.Optics` of the checked point ``p`` (None for optics sharp):
    the default lenses (a preset rig's) with the point's lens parameters put in. ValueError
    (one line, naming the key) for a lens that cannot work."""
    from experiments.harness.parameters import LENS_PARAMETERS
    from sim.render.lens import Optics

    if p["optics"] == "sharp":
        return None
    rig, preset = rig_of(p)
    base = Optics() if preset is None else preset.optics
    if base is None:
        raise ValueError(f"optics: preset {p['rig']} has ideal pinholes (optics: sharp); pass "
                         "optics: sharp")
    optics = base.adjusted(**{k: p[k] for k in LENS_PARAMETERS})
    try:
        optics.check_for(rig)
    except ValueError as exc:  # only a focus distance can be wrong for the rig
        raise ValueError(f"focus_m: {exc}") from None
    return optics


def fill_device_defaults(p: dict, given) -> None:
    """Fill in the point ``p``'s pattern, engine and optics: a preset rig's (its
    pattern_options too, under the point's own, when the point casts the preset's family),
    else snb, spacetime and thin-lens. ValueError for a default-rig parameter ``given``
    (the point as written) beside a rig."""
    from experiments.harness.parameters import PARAMETERS

    preset = None
    if p["dataset"] is None and p["rig"] is not None:
        for key in DEFAULT_RIG_PARAMETERS:  # a filled-in point holds them at the defaults
            default = PARAMETERS[key].default
            if key in given and given[key] is not None and (
                    list(given[key]) != list(default) if isinstance(default, tuple)
                    else given[key] != default):
                raise ValueError(f"{key}: rig {p['rig']} fixes the rig; leave {key} out, or "
                                 "edit the rig")
        preset = rig_of(p)[1]
    if preset is None:
        p["pattern"] = p["pattern"] or "snb"
        p["engine"] = p["engine"] or "spacetime"
        p["optics"] = p["optics"] or "thin-lens"
        return
    p["pattern"] = p["pattern"] or preset.pattern
    if p["pattern"] == preset.pattern and preset.pattern_options:
        p["pattern_options"] = {**preset.pattern_options, **(p["pattern_options"] or {})}
    p["engine"] = p["engine"] or preset.engine
    p["optics"] = p["optics"] or ("sharp" if preset.optics is None else "thin-lens")
