"""``activestereo presets [NAME]``: the shipped sensor presets, or one preset's numbers and
where each comes from."""

from __future__ import annotations

import json
import math
import sys

HELP = "list the sensor presets (render --rig preset:NAME), or one preset's numbers and sources"


def add_arguments(parser) -> None:
    parser.add_argument("preset", nargs="?", default=None, metavar="NAME",
                        help="a shipped preset or a preset YAML file: print every number and "
                             "its source (default: list the shipped presets)")
    parser.add_argument("--rig-file", default=None, metavar="FILE",
                        help="with NAME: also write its rig as a rig file (OpenCV YAML, "
                             "docs/rig.md), to edit or to pass to --rig")
    parser.add_argument("--print-json", action="store_true",
                        help="print JSON instead of text")


def _summary(preset) -> dict:
    """The numbers a user compares presets by."""
    rig = preset.rig
    left = rig.left
    return {"name": preset.name, "size": [left.width, left.height],
            "baseline_m": round(rig.baseline, 6), "focal_px": round(left.f, 3),
            "hfov_deg": round(math.degrees(2 * math.atan(left.width / 2 / left.f)), 2),
            "projector": [rig.projector.width, rig.projector.height],
            "pattern": preset.pattern, "ndisp": rig.ndisp,
            "working_range_m": list(rig.working_range),
            "min_depth_m": round(left.f * rig.baseline / (rig.ndisp - 1), 4),
            "engine": preset.engine, "summary": " ".join(preset.summary.split())}


def _text(value) -> str:
    """A value as the preset file writes it (inf, not JSON's Infinity)."""
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return json.dumps(value)


def run(args) -> int:
    from experiments.cli.common import CommandError, output_file
    from experiments.harness.point_devices import load_checked_preset
    from sim.presets import preset_names, preset_numbers

    if args.preset is None:
        if args.rig_file:
            raise CommandError("--rig-file writes one preset's rig; pass a preset NAME too")
        rows = [_summary(load_checked_preset(n)) for n in preset_names()]
        if args.print_json:
            print(json.dumps(rows, indent=2))
            return 0
        for r in rows:
            print(f"{r['name']:<11} {r['size'][0]}x{r['size'][1]}, baseline "
                  f"{r['baseline_m'] * 1e3:g} mm, HFOV {r['hfov_deg']:g} deg, {r['pattern']} "
                  f"pattern, ndisp {r['ndisp']} (depth >= {r['min_depth_m']:g} m), engine "
                  f"{r['engine']}\n            {r['summary']}")
        print("render through one: activestereo render SCENE --rig preset:NAME --out DIR; "
              "its numbers and sources: activestereo presets NAME", file=sys.stderr)
        return 0
    try:
        preset = load_checked_preset(args.preset)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    values = preset_numbers(preset.record)
    if args.rig_file:
        path = output_file("--rig-file", args.rig_file, f"{preset.name}.yaml")
        preset.rig.write_opencv_yaml(path)
    if args.print_json:
        print(json.dumps({**_summary(preset), "file": str(preset.path),
                          "sha256": preset.sha256,
                          "numbers": {k: {"value": _text(values[k]) if isinstance(values[k], float)
                                                and math.isinf(values[k]) else values[k],
                                                "source": preset.sources[k]}
                                      for k in sorted(values)}}, indent=2, default=str))
        return 0
    s = _summary(preset)
    print(f"{preset.name}: {s['summary']}\nfile {preset.path} (sha256 {preset.sha256[:16]}); "
          f"min depth at ndisp {s['ndisp']}: {s['min_depth_m']:g} m")
    width = max(len(k) for k in values)
    for key in sorted(values):
        print(f"  {key:<{width}}  {_text(values[key]):<28} "
              f"{preset.sources[key]}")
    if args.rig_file:
        print(f"rig file -> {args.rig_file}", file=sys.stderr)
    return 0
