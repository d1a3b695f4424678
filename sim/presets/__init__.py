"""Sensor presets: shipped descriptions of whole active-stereo devices (``docs/presets.md``).

A preset is a plain YAML file: the rig (the keys of a rig file, ``docs/rig.md``), the
projector's pattern (a registered family and its parameters), the sensor model, the lenses,
the matching engine the device runs, and ``sources``: where each number comes from, or
"assumed". ``render --rig preset:NAME`` (or ``preset:FILE.yaml``) renders through one, and
``activestereo presets`` lists them. The shipped presets are *classes* of sensors ("D435-like"),
not a vendor's calibration: their patterns are the :mod:`sim.patterns.dots` approximation.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Preset", "PresetError", "PRESET_PREFIX", "is_preset", "load_preset",
           "preset_names", "preset_path", "number_paths", "preset_numbers"]

#: the prefix of a preset where a rig is asked for: ``--rig preset:d435-like``
PRESET_PREFIX = "preset:"
#: the top-level keys of a preset file, in the order they are written
PRESET_KEYS = ("name", "summary", "rig", "pattern", "pattern_options", "sensor", "optics",
               "engine", "sources")
_FOLDER = Path(__file__).parent


class PresetError(ValueError):
    """A preset that cannot be used: one line naming the file, the key and what to write."""


@dataclass(frozen=True)
class Preset:
    """One device. rig: :class:`sim.geometry.Rig`; pattern / pattern_options: the projector's
    family and its parameters; sensor: :class:`sim.sensor.SensorModel`; optics:
    :class:`sim.render.lens.Optics` (None: ideal pinholes); engine: the registered matching
    engine the device runs; sources: ``"section.key"`` -> where that number comes from;
    sha256: of the file's bytes."""

    name: str
    summary: str
    rig: object
    pattern: str
    pattern_options: dict
    sensor: object
    optics: object
    engine: str
    sources: dict
    path: Path
    sha256: str
    record: dict = field(repr=False, default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-able provenance (capture.json's ``preset``): name, file name, sha256."""
        return {"name": self.name, "file": self.path.name, "sha256": self.sha256}


def preset_names() -> tuple[str, ...]:
    """The shipped presets' names, sorted."""
    return tuple(sorted(p.stem for p in _FOLDER.glob("*.yaml")))


def is_preset(text) -> bool:
    """True when ``text`` names a preset (``preset:NAME`` or ``preset:FILE.yaml``)."""
    return isinstance(text, str) and text.startswith(PRESET_PREFIX)


def preset_path(spec: str) -> Path:
    """The file of ``spec`` (``preset:NAME``, ``preset:FILE.yaml``, a shipped name or a path);
    PresetError naming the shipped presets when there is none."""
    text = spec[len(PRESET_PREFIX):] if is_preset(spec) else spec
    if not text:
        raise PresetError(f"{PRESET_PREFIX} needs a preset: pass preset:NAME (one of "
                          f"{', '.join(preset_names())}) or preset:FILE.yaml")
    if text in preset_names():
        return _FOLDER / f"{text}.yaml"
    path = Path(text)
    if path.is_dir():
        raise PresetError(f"preset file {path} is a folder; pass a preset YAML file, or one of "
                          f"{', '.join(preset_names())}")
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise PresetError(f"preset file {path}: no such file; check the path, or pass one "
                              f"of {', '.join(preset_names())}")
        return path
    raise PresetError(f"unknown preset {text!r}; pass one of {', '.join(preset_names())} or "
                      "a preset YAML file (docs/presets.md)")


def preset_numbers(record: dict) -> dict:
    """Every number of a preset record that needs a source: ``"section.key"`` -> its value
    as written (nested keys joined with dots; a matrix is one number here)."""
    out = {}
    for section in ("rig", "pattern_options", "sensor", "optics"):
        stack = [(section, record.get(section))]
        while stack:
            prefix, v = stack.pop()
            if isinstance(v, dict):
                stack.extend((f"{prefix}.{k}", x) for k, x in v.items())
            elif prefix != section:
                out[prefix] = v
    return out


def number_paths(record: dict) -> list[str]:
    """The sorted keys of :func:`preset_numbers`: the numbers that need a source."""
    return sorted(preset_numbers(record))


def _opencv_text(rig: dict) -> str:
    """The rig section as an OpenCV FileStorage YAML text (JSON lists are YAML flow lists)."""
    lines = ["%YAML:1.0", "---"]
    lines += [f"{key}: {json.dumps(value)}" for key, value in rig.items()]
    return "\n".join(lines) + "\n"


def load_preset(spec: str) -> Preset:
    """The preset of ``spec`` (``preset:NAME``, ``preset:FILE.yaml``, a name or a path),
    checked whole: PresetError (one line, naming the file and the key) for any mistake."""
    from scenes.yaml_loader import YamlError, parse_yaml
    from sim.geometry import Rig
    from sim.geometry.rig_files import read_rig_file
    from sim.patterns import FAMILIES, get_family
    from sim.patterns.families import family_arguments
    from sim.render.lens import Optics
    from sim.sensor import SensorModel

    path = preset_path(spec)
    data = path.read_bytes()

    def fail(key, problem):
        raise PresetError(f"preset file {path}: {key} {problem}")

    try:  # the project's safe loader: a duplicate key is an error, not the last one wins
        record = parse_yaml(data.decode("utf-8"), str(path))
    except UnicodeDecodeError:
        raise PresetError(f"preset file {path}: not a YAML mapping (not UTF-8 text); see "
                          "docs/presets.md") from None
    except YamlError as exc:
        raise PresetError(f"preset file {path}: not a YAML mapping ({exc}); see "
                          "docs/presets.md") from None
    if not isinstance(record, dict):
        raise PresetError(f"preset file {path}: not a YAML mapping of the keys "
                          f"{', '.join(PRESET_KEYS)}; see docs/presets.md")
    for key in record:
        if key not in PRESET_KEYS:
            fail(key, f"is not a preset key; the keys are {', '.join(PRESET_KEYS)}")
    for key in ("name", "rig", "pattern", "engine"):
        if key not in record:
            fail(key, "is missing; see docs/presets.md")
    for key in ("name", "summary", "pattern", "engine"):
        if key in record and not isinstance(record[key], str):
            fail(key, f"is {record[key]!r}; write a text")
    for key in ("rig", "sensor", "sources", "pattern_options"):
        if record.get(key) is not None and not isinstance(record[key], dict):
            fail(key, "is not a mapping; write 'key: value' lines under it")

    try:
        rig = Rig(**read_rig_file(f"{path} (rig)", _opencv_text(record["rig"])))
    except ValueError as exc:
        raise PresetError(str(exc).replace("rig file ", "preset file ", 1)) from None
    if not rig.is_rectified:
        fail("rig", "is not rectified (distortion, verged or offset cameras); a preset is a "
             "depth camera, which rectifies on the chip: write a rectified pair (K1 = K2, no "
             "D1 / D2, baseline_m without verge_deg), or use the rig file with render --rig")

    pattern = record["pattern"]
    options = dict(record.get("pattern_options") or {})
    if pattern not in FAMILIES:
        fail("pattern", f"is {pattern!r}; write one of {', '.join(FAMILIES)}")
    try:
        family_arguments(get_family(pattern), 0, dict(options))
    except ValueError as exc:
        fail("pattern_options", f"are not {pattern}'s: {exc}")

    try:
        sensor = SensorModel(**(record.get("sensor") or {}))
    except TypeError as exc:
        fail("sensor", f"has a key SensorModel has not ({exc}); write exposure, ambient, gain, "
             "electrons_per_dn, read_noise, bits or noise")
    except ValueError as exc:
        fail("sensor", str(exc).replace("SensorModel.", ""))

    optics_record = record.get("optics", {})
    if optics_record == "sharp":
        optics = None
    else:
        if not isinstance(optics_record, dict) or set(optics_record) - {"camera", "projector"}:
            fail("optics", "is not 'sharp' or a mapping of camera: and projector: lenses")
        defaults = Optics().to_dict()
        try:
            optics = Optics.from_dict({device: {**defaults[device],
                                                **(optics_record.get(device) or {})}
                                       for device in ("camera", "projector")})
            optics.check_for(rig)
        except (TypeError, ValueError) as exc:
            fail("optics", f"cannot be lenses of this rig: {exc}")

    sources = {str(k): str(v).strip() for k, v in (record.get("sources") or {}).items()
               if v is not None and str(v).strip()}
    missing = [p for p in number_paths(record) if p not in sources]
    if missing:
        fail("sources", f"has no entry for {', '.join(missing)}; give every number its "
             "source, or 'assumed'")
    return Preset(name=record["name"], summary=record.get("summary", ""), rig=rig,
                  pattern=pattern, pattern_options=options, sensor=sensor, optics=optics,
                  engine=record["engine"], sources=sources, path=path,
                  sha256=hashlib.sha256(data).hexdigest(), record=record)


def focal_for_fov(width_px: int, fov_deg: float) -> float:
    """The focal length in px of a pinhole ``width_px`` wide with horizontal field of view
    ``fov_deg`` degrees: (W / 2) / tan(FOV / 2)."""
    return (width_px / 2) / math.tan(math.radians(fov_deg) / 2)
