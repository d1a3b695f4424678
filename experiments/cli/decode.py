"""`activestereo decode`: decode a structured-light dataset into projector coordinates, depth
and disparity, and score them against the exact correspondences (docs/decoding.md)."""

from __future__ import annotations

import numpy as np

from experiments.cli.argument_types import number, positive_int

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
    parser.add_argument("--code", default=None, metavar="FAMILY",
                        help="the pattern family to decode (default: the one the dataset was "
                             "rendered with; another is refused)")
    parser.add_argument("--max-disp", type=positive_int, default=None,
                        help="disparities d < MAX are searched when matching the two views' "
                             "columns (default: calib.txt ndisp)")
    fraction = number(minimum=0, maximum=1, unit="of full scale")
    parser.add_argument("--white-threshold", type=fraction, default=None, metavar="F",
                        help="least plane-minus-inverse difference of a decided bit, a fraction "
                             "of full scale (default 5/255, OpenCV's)")
    parser.add_argument("--black-threshold", type=fraction, default=None, metavar="F",
                        help="least white-minus-black difference of a lit pixel (shadow mask), "
                             "a fraction of full scale (default 10/255; OpenCV uses 40/255)")


def _scores(ds, decoded, stripe_px: int | None) -> dict:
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
    family, layout = decode_layout(ds.meta, code=args.code)
    white = WHITE_THRESHOLD if args.white_threshold is None else args.white_threshold
    black = BLACK_THRESHOLD if args.black_threshold is None else args.black_threshold
    decoded = decode_source(ds, code=args.code, max_disp=args.max_disp, white_threshold=white,
                            black_threshold=black)
    stripe_px = None if "phase" in layout else layout["columns"]["stripe_px"]
    scores = _scores(ds, decoded, stripe_px)
    with writing("--out", out, whole=False):
        out.mkdir(parents=True, exist_ok=True)
        write_pfm(out / "projcol0.pfm", decoded.column[0])
        write_pfm(out / "projcol1.pfm", decoded.column[1])
        if decoded.row is not None:
            write_pfm(out / "projrow0.pfm", decoded.row[0])
        write_pfm(out / "depth0.pfm", decoded.depth)
        if decoded.disparity_projector is not None:
            write_pfm(out / "disp0_projector.pfm", decoded.disparity_projector)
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
                  "timing": decoded.timing, "outputs": {k: v for k, v in OUTPUTS.items()
                                                        if (out / k).exists()},
                  **scores}
        write_json(out / "decode.json", record, strict=False)
    print(f"{family}: {ds.shape[1]}x{ds.shape[0]}, decoded in "
          f"{decoded.timing['decode_s'] * 1e3:.1f} ms (both views)")
    for view, regions in scores["correspondence"].items():
        print(f"  {view} columns vs exact: {summary_line(regions['all'])}")
    for name, regions in scores["disparity"].items():
        nonocc = regions.get("nonocc", {})
        bad = nonocc.get("bad_1_0")
        rms = nonocc.get("rms")
        if bad is not None:
            print(f"  disparity ({name}): bad > 1 px {100 * bad:.2f}%, RMS "
                  f"{rms if rms is None else f'{rms:.3f}'} px (nonocc)")
    print(f"wrote {out} ({', '.join(sorted(p.name for p in out.iterdir()))})")
    return 0


def _points(ds, depth: np.ndarray) -> np.ndarray:
    """(N, 3) left-camera-frame points (m) of the finite depths, row-major."""
    from sim.geometry import Rig

    cam = Rig.from_dict(ds.meta["rig"]).left
    ys, xs = np.nonzero(np.isfinite(depth))
    z = depth[ys, xs].astype(np.float64)
    xn, yn = cam.normalized(xs.astype(np.float64), ys.astype(np.float64))
    return np.stack([xn * z, yn * z, z], -1)


__all__ = ["HELP", "OUTPUTS", "add_arguments", "run"]
