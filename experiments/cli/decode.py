"""`activestereo decode`: decode a structured-light dataset into projector coordinates, depth
and disparity, and score them against the exact correspondences (docs/decoding.md)."""

from __future__ import annotations

import numpy as np

from experiments.cli.argument_types import integer, number

HELP = ("decode a dataset rendered with a structured-light set (gray-complementary, xor-02, "
        "xor-04, phase-shift) into projector columns, depth and disparity")

#: the files decode writes into --out (decode.json last: a folder with it is complete)
OUTPUTS = {
    "projcol0.pfm": "left projector columns (projector px; INF = not decoded)",
    "projcol1.pfm": "right projector columns",
    "projrow0.pfm": "left projector rows (sets with row planes)",
    "depth0.pfm": "left camera-z depth by camera-projector triangulation (m)",
    "disp0_projector.pfm": "left disparity of that depth (px; rectified rigs)",
    "disp0_stereo.pfm": "left disparity of the two views' columns matched along rows (px)",
    "projcol0.png": "the left columns in colour",
    "projcol0_error.png": "decoded minus exact column, -1..1 projector px (with GT)",
    "points.ply": "the triangulated points (left camera frame, m)",
    "decode.json": "settings, timing, correspondence and disparity scores",
}


def add_arguments(parser):
    parser.add_argument("dataset", help="dataset folder written by activestereo render with a "
                                        "decodable --pattern (its capture.json names the set)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="folder to write the maps into (created; files: "
                             f"{', '.join(OUTPUTS)})")
    from sim.patterns.decodable import DECODABLE_FAMILIES

    parser.add_argument("--pattern", "--code", dest="pattern", default=None, metavar="FAMILY",
                        choices=DECODABLE_FAMILIES,
                        help=f"the pattern family to decode: {', '.join(DECODABLE_FAMILIES)} "
                             "(default: the one the dataset was rendered with; another is "
                             "refused)")
    parser.add_argument("--max-disp", type=integer(minimum=2), default=None, metavar="MAX_DISP",
                        help="disparities d < MAX are searched when matching the two views' "
                             "columns (default: calib.txt ndisp)")
    fraction = number(minimum=0, maximum=1, unit="of full scale")
    parser.add_argument("--white-threshold", type=fraction, default=None, metavar="F",
                        help="least plane-minus-inverse difference of a decided bit, a fraction "
                             "of full scale (default 5/255, OpenCV's; 0 for a phase-shift set's "
                             "period code, whose unwrapping tolerates a bit off by half a "
                             "period)")
    parser.add_argument("--black-threshold", type=fraction, default=None, metavar="F",
                        help="least white-minus-black difference of a lit pixel (shadow mask), "
                             "a fraction of full scale (default 10/255; OpenCV uses 40/255)")


def _scores(ds, decoded, stripe_px: int | None, row_stripe_px: int | None) -> dict:
    """Correspondence scores per view and region (with GT), and the engines' disparity
    scores of the two disparity maps."""
    from experiments.evaluation.correspondence import correspondence_regions
    from experiments.evaluation.regions import score_dataset_maps

    out: dict = {"correspondence": {}, "disparity": {}}
    classes = (ds.meta.get("materials") or {}).get("classes")
    materials = (ds.material, classes) if classes and ds.material is not None else None
    for view, gt, mask, mats in (("left", ds.proj_col, ds.mask, materials),
                                 ("right", ds.proj_col_right, None, None)):
        if gt is not None:
            out["correspondence"][view] = correspondence_regions(
                decoded.column[0 if view == "left" else 1], gt, mask=mask, materials=mats,
                stripe_px=stripe_px)
    if decoded.row is not None and ds.proj_row is not None:
        out["correspondence"]["left rows"] = correspondence_regions(
            decoded.row[0], ds.proj_row, mask=ds.mask, stripe_px=row_stripe_px)
    if ds.gt_disparity is not None:
        for name, disp in (("projector", decoded.disparity_projector),
                           ("stereo", decoded.disparity_stereo)):
            if disp is not None:
                out["disparity"][name] = score_dataset_maps(ds, {0: disp})
    return out


def run(args) -> int:
    from experiments.cli.common import input_folder, output_folder, reading, writing
    from experiments.evaluation.correspondence import summary_line
    from experiments.evaluation.visualize import colorize, colorize_error
    from experiments.harness.decode import (
        BLACK_THRESHOLD,
        PHASE_WHITE_THRESHOLD,
        WHITE_THRESHOLD,
        decode_layout,
        decode_source,
    )
    from sim.dataset import load_dataset
    from sim.io import write_json, write_pfm, write_ply, write_png

    input_folder(args.dataset, "dataset")
    out = output_folder("--out", args.out)
    with reading(args.dataset):
        ds = load_dataset(args.dataset)
    family, layout = decode_layout(ds.meta, code=args.pattern)
    if ds.meta.get("scene", {}).get("dynamic"):
        raise ValueError(f"{ds.path} is a moving scene: a code of many frames cannot be decoded "
                         "across motion; render a static scene")
    default_white = PHASE_WHITE_THRESHOLD if "phase" in layout else WHITE_THRESHOLD
    white = default_white if args.white_threshold is None else args.white_threshold
    black = BLACK_THRESHOLD if args.black_threshold is None else args.black_threshold
    import time

    def decode():
        return decode_source(ds, code=args.pattern, max_disp=args.max_disp,
                             white_threshold=white, black_threshold=black)

    t0 = time.perf_counter()
    decode()  # the first call loads (or compiles) numba's kernels: the timed one is the second
    first_call_s = time.perf_counter() - t0
    decoded = decode()
    stripe_px = None if "phase" in layout else layout["columns"]["stripe_px"]
    row_stripe_px = layout["rows"]["stripe_px"] if "rows" in layout else None
    scores = _scores(ds, decoded, stripe_px, row_stripe_px)
    with writing("--out", out, whole=False):
        out.mkdir(parents=True, exist_ok=True)
        write_pfm(out / "projcol0.pfm", decoded.column[0])
        write_pfm(out / "projcol1.pfm", decoded.column[1])
        if decoded.row is not None:
            write_pfm(out / "projrow0.pfm", decoded.row[0])
        write_pfm(out / "depth0.pfm", decoded.depth)
        if decoded.disparity_projector is not None:
            write_pfm(out / "disp0_projector.pfm", decoded.disparity_projector)
        if decoded.disparity_stereo is not None:
            write_pfm(out / "disp0_stereo.pfm", decoded.disparity_stereo)
        width = float((ds.meta["rig"]["projector"])["width"])
        write_png(out / "projcol0.png", colorize(decoded.column[0], vmin=0, vmax=width - 1))
        if ds.proj_col is not None:
            write_png(out / "projcol0_error.png",
                      colorize_error(decoded.column[0], ds.proj_col, limit=1.0))
        points = _points(ds, decoded.depth)
        write_ply(out / "points.ply", points, None,
                  comment=f"activestereo decode {family}: camera-projector triangulation, left "
                          "camera frame, metres")
        record = {"dataset": str(ds.path), "family": family, "layout": layout,
                  "white_threshold": white, "black_threshold": black,
                  "timing": {**decoded.timing, "first_call_s": first_call_s},
                  "outputs": {k: v for k, v in OUTPUTS.items() if (out / k).exists()},
                  **scores}
        write_json(out / "decode.json", record, strict=False)
    t = decoded.timing
    print(f"{family}: {ds.shape[1]}x{ds.shape[0]}, both views decoded in "
          f"{t['decode_s'] * 1e3:.1f} ms, triangulated in {t['triangulate_s'] * 1e3:.1f} ms, "
          f"matched in {t['match_s'] * 1e3:.1f} ms (after a first call of {first_call_s:.2f} s, "
          "which loads numba's kernels)")
    for view, regions in scores["correspondence"].items():
        print(f"  {view} columns vs exact: {summary_line(regions['all'])}")
    for name, regions in scores["disparity"].items():
        nonocc = regions.get("nonocc", {})
        bad, rms = nonocc.get("bad_1_0"), nonocc.get("rms")
        if bad is not None:
            rms_text = "n/a" if rms is None or not np.isfinite(rms) else f"{rms:.3f} px"
            print(f"  disparity ({name}): bad-1 {100 * bad:.2f}%, rms {rms_text} (nonocc)")
    if decoded.disparity_stereo is None:
        print("  no disparity maps: the rig is not rectified (its rows do not correspond); "
              "depth0.pfm is the triangulated depth")
    print(f"wrote {out} ({', '.join(sorted(p.name for p in out.iterdir()))})")
    return 0


def _points(ds, depth: np.ndarray) -> np.ndarray:
    """(N, 3) left-camera-frame points (m) of the finite depths, row-major."""
    from experiments.harness.decode import camera_rays
    from sim.geometry import Rig

    ys, xs = np.nonzero(np.isfinite(depth))
    rays = camera_rays(Rig.from_dict(ds.meta["rig"]).left)[ys, xs]
    return rays * depth[ys, xs].astype(np.float64)[:, None]


__all__ = ["HELP", "OUTPUTS", "add_arguments", "run"]
