"""`activestereo patterns`: write a pattern set as exact binary PNGs plus a JSON description."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sim.formats import write_json, write_png
from sim.patterns import FAMILIES, PatternSet, pattern_set, single_shot_snb

HELP = "write a projector pattern set (binary 8-bit PNG per plane + patterns.json)"

_PLANE_RE = re.compile(r"^plane_(\d+)\.png$")


def add_pattern_arguments(parser) -> None:
    """Options shared by `patterns` and `uniqueness` that choose a pattern set."""
    parser.add_argument("family", choices=FAMILIES, help="pattern family")
    parser.add_argument("--width", type=int, default=1024, help="projector width px (1024)")
    parser.add_argument("--height", type=int, default=768, help="projector height px (768)")
    parser.add_argument("--stripe-px", type=int, default=4,
                        help="stripe width in projector px (4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random family (0)")
    parser.add_argument("--planes", type=int, default=None,
                        help="random: number of planes (7); gray: planes, N = 2**planes")
    parser.add_argument("--k", type=int, default=7,
                        help="alphabet size: prime for snb; symbols for debruijn-separator/xor "
                             "(7); gray's default N = k(k-1)")
    parser.add_argument("--n-stripes", type=int, default=None,
                        help="gray: stripes N the code spans; random: tiling period")
    parser.add_argument("--single-shot", action="store_true",
                        help="snb only: one image with each stripe's bits stacked in y bands")
    parser.add_argument("--band-px", type=int, default=2,
                        help="single-shot: rows per bit band (2)")


def build_patterns(args) -> PatternSet:
    """The PatternSet the shared options describe."""
    if args.single_shot:
        if args.family != "snb":
            raise ValueError(f"--single-shot is only for the snb family, not {args.family}")
        if args.planes is not None or args.n_stripes is not None:
            raise ValueError("--single-shot takes no --planes / --n-stripes")
        return single_shot_snb(width=args.width, height=args.height, stripe_px=args.stripe_px,
                               band_px=args.band_px, k=args.k)
    return pattern_set(args.family, width=args.width, height=args.height,
                       stripe_px=args.stripe_px, seed=args.seed, n_planes=args.planes,
                       k=args.k, n_stripes=args.n_stripes)


def add_arguments(parser) -> None:
    add_pattern_arguments(parser)
    parser.add_argument("--out", required=True, help="output folder")


def describe(ps: PatternSet, plane_files: list[str]) -> dict:
    """JSON-ready description of a written pattern set."""
    return {
        "family": ps.family,
        "params": ps.params,
        "planes": plane_files,
        "n_stripes": ps.n_stripes,
        "sequence": None if ps.sequence is None else ps.sequence.tolist(),
        "codewords": ["".join(str(int(b)) for b in cw) for cw in ps.codewords],
        "codeword_bits": ("y bands, top band first" if ps.params.get("single_shot")
                          else "plane_00 first"),
        "pixel_values": "0 = dark, 255 = lit",
    }


def run(args) -> int:
    ps = build_patterns(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder; pass a folder path")
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for t, img in enumerate(ps.images):
        name = f"plane_{t:02d}.png"
        write_png(out / name, (img > 0.5).astype(np.uint8) * np.uint8(255))
        files.append(name)
    stale = [p for p in out.iterdir()
             if (m := _PLANE_RE.match(p.name)) and int(m.group(1)) >= len(files)]
    for p in stale:
        p.unlink()
    write_json(out / "patterns.json", describe(ps, files))
    h, w = ps.images.shape[1:]
    period = ps.params.get("period_stripes")
    print(f"wrote {len(files)} plane(s) {files[0]}..{files[-1]} ({ps.family}, {w}x{h} px, "
          f"stripe {ps.stripe_px} px, {ps.n_stripes} stripes, period {period} stripes) "
          f"and patterns.json to {out}")
    if stale:
        print(f"removed {len(stale)} stale plane file(s) from an earlier, larger set")
    return 0
