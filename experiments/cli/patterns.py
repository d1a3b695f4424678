"""`activestereo patterns`: write a pattern set as exact binary PNGs plus a JSON description."""

from __future__ import annotations

import argparse
import re

import numpy as np

from experiments.cli.argument_types import integer, positive_int
from sim.io import write_json, write_png
from sim.patterns import FAMILIES, FamilyParameter, PatternSet, get_family, pattern_set

HELP = "write a projector pattern set (binary 8-bit PNG per plane + patterns.json)"

_PLANE_RE = re.compile(r"^plane_(\d+)\.png$")


def family_parameters() -> dict[str, list[tuple[str, FamilyParameter]]]:
    """Every registered family parameter: name -> [(family name, its declaration), ...]."""
    by_name: dict[str, list[tuple[str, FamilyParameter]]] = {}
    for family in FAMILIES.values():
        for p in family.parameters:
            by_name.setdefault(p.name, []).append((family.name, p))
    return by_name


def pattern_families() -> list[str]:
    """The families that have images (every registered one but the projector off)."""
    return [name for name, f in FAMILIES.items() if f.kind != "off"]


def family_help() -> str:
    """Help text of the family argument: every family with images and its description."""
    return "pattern family: " + "; ".join(
        f"{f.name} = {f.description}" for f in FAMILIES.values()
        if f.kind != "off").replace("%", "%%")


def _parameter_help(uses: list[tuple[str, FamilyParameter]]) -> str:
    """'fam1, fam2: help; fam3: other help' for one parameter shared by several families."""
    by_help: dict[str, list[str]] = {}
    for family, p in uses:
        by_help.setdefault(p.help, []).append(family)
    text = "; ".join(f"{', '.join(fams)}: {h}" for h, fams in by_help.items())
    return text.replace("%", "%%")


def add_pattern_arguments(parser) -> None:
    """Options shared by `patterns` and `uniqueness` that choose a pattern set: the family,
    the projector, and one option per registered family parameter (default: the family's)."""
    parser.add_argument("family", choices=pattern_families(), help=family_help())
    parser.add_argument("--width", type=positive_int, default=1024,
                        help="projector width px (1024)")
    parser.add_argument("--height", type=positive_int, default=768,
                        help="projector height px (768)")
    parser.add_argument("--stripe-px", type=positive_int, default=4,
                        help="stripe width in projector px (4)")
    for name, uses in family_parameters().items():
        flag = uses[0][1].cli_flag
        minimum = min(p.minimum for _, p in uses)  # a family's own maximum is its check's
        parser.add_argument(flag, dest=name, type=integer(minimum=minimum), default=None,
                            metavar=flag[2:].replace("-", "_").upper(), help=_parameter_help(uses))
    parser.add_argument("--single-shot", action="store_true",
                        help=argparse.SUPPRESS)  # deprecated: the family single-shot


def given_family_options(args, family: str | None, skip=()) -> dict:
    """The family parameters given on the command line (``args``, one attribute per
    registered parameter, None when not given; those in ``skip`` left out), checked against
    ``family`` (None: a pattern file, which takes none); ValueError for one it does not take."""
    by_name = family_parameters()
    given = {n: getattr(args, n) for n in by_name
             if n not in skip and getattr(args, n, None) is not None}
    takes = get_family(family).parameter_names if family is not None else ()
    for n in given:
        if n not in takes:
            flag = by_name[n][0][1].cli_flag
            if family is None:
                raise ValueError(f"{flag} does not apply to a pattern file; leave it out")
            users = ", ".join(fam for fam, _ in by_name[n])
            raise ValueError(f"{flag} does not apply to {family} (only to {users}); "
                             "leave it out")
    return given


def build_patterns(args) -> PatternSet:
    """The PatternSet the shared options describe."""
    name = args.family
    if getattr(args, "single_shot", False):  # the old spelling of the family single-shot
        if name != "snb":
            raise ValueError(f"--single-shot is only for the snb family, not {name}; pass the "
                             "family single-shot")
        name = "single-shot"
    family = get_family(name)
    given = given_family_options(args, family.name)
    return pattern_set(family.name, width=args.width, height=args.height,
                       stripe_px=args.stripe_px, **given)


def add_arguments(parser) -> None:
    add_pattern_arguments(parser)
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")


def describe(ps: PatternSet, plane_files: list[str]) -> dict:
    """JSON-ready description of a written pattern set (``PatternSet.from_dict`` reads it)."""
    return {
        "family": ps.family,
        "params": ps.params,
        "planes": plane_files,
        "n_stripes": ps.n_stripes,
        "sequence": None if ps.sequence is None else ps.sequence.tolist(),
        "codewords": ["".join(str(int(b)) for b in cw) for cw in ps.codewords],
        "codeword_bits": ("y bands, top band first" if ps.params.get("single_shot")
                          else "plane_00 first"),
        "pixel_values": ("0 = dark, 255 = lit" if _binary(ps) else
                         "8-bit grey: round(255 x the value sent to the projector)"),
        "parameters": ps.parameters,
        "n_patterns": ps.n_frames,
        "shape": list(ps.images.shape),
        "sha256": ps.sha256,
    }


def _binary(ps: PatternSet) -> bool:
    """True when every value of the set is 0 or 1."""
    return bool(np.isin(ps.images, (0.0, 1.0)).all())


def _layout_text(ps: PatternSet) -> str:
    """What a decodable set holds (its params["decode"]), in a few words."""
    decode = ps.params.get("decode") or {}
    parts = []
    if "phase" in decode:
        parts.append(f"{len(decode['phase']['steps'])} phase steps of period "
                     f"{decode['phase']['period_px']} px")
    for axis in ("columns", "rows"):
        if axis in decode:
            d = decode[axis]
            parts.append(f"{len(d['planes'])} {axis[:-1]} planes + inverses over "
                         f"{d['n_stripes']} stripes of {d['stripe_px']} px")
    if decode:
        parts.append("black, white")
    if "n_dots" in ps.params:
        parts.append(f"{ps.params['n_dots']} dots of {ps.params['dot_px']} px, "
                     f"{ps.params['spacing_px']} px apart or more, {100 * ps.params['fill']:.1f} "
                     "% lit")
    if "source" in ps.params:
        parts.append(f"from {ps.params['source']}")
    return ", ".join(parts) or f"stripe {ps.stripe_px} px"


def run(args) -> int:
    from experiments.cli.common import output_folder, writing

    out = output_folder("--out", args.out)
    ps = build_patterns(args)
    with writing("--out", out, whole=False):  # plane by plane: Ctrl-C is said to leave a mix
        out.mkdir(parents=True, exist_ok=True)
        files = []
        binary = _binary(ps)
        for t, img in enumerate(ps.images):
            name = f"plane_{t:02d}.png"
            grey = ((img > 0.5).astype(np.uint8) * np.uint8(255) if binary
                    else np.clip(np.rint(img * 255), 0, 255).astype(np.uint8))
            write_png(out / name, grey)
            files.append(name)
        stale = [p for p in out.iterdir()
                 if (m := _PLANE_RE.match(p.name)) and int(m.group(1)) >= len(files)]
        for p in stale:
            p.unlink()
        write_json(out / "patterns.json", describe(ps, files))
    h, w = ps.images.shape[1:]
    period = ps.params.get("period_stripes")
    layout = (f"stripe {ps.stripe_px} px, {ps.n_stripes} stripes, period {period} stripes"
              if period else _layout_text(ps))
    print(f"wrote {len(files)} plane(s) {files[0]}..{files[-1]} ({ps.family}, {w}x{h} px, "
          f"{layout}) and patterns.json to {out}")
    if stale:
        print(f"removed {len(stale)} stale plane file(s) from an earlier, larger set")
    return 0
