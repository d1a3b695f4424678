"""``activestereo reproduce``: the paper's pattern comparison (Table I, Figs. 1, 7, 8, 9)."""

from __future__ import annotations

HELP = "reproduce the paper's pattern comparison (Table I, Figs. 1/7/8/9) into a folder"


def add_arguments(parser):
    parser.add_argument("--out", default="results/paper",
                        help="output folder (default: %(default)s)")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="rig resolution factor: 1.0 = 640x480 cameras (default)")
    parser.add_argument("--trials", type=int, default=20,
                        help="noise trials for the per-pixel stddev (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=13,
                        help="stop-motion frames of the dynamic scene (default: %(default)s)")
    parser.add_argument("--max-wt", type=int, default=7, help="largest temporal window (default 7)")
    parser.add_argument("--scene", default="table", help="static scene (default: %(default)s)")
    parser.add_argument("--dynamic-scene", default="table-moving",
                        help="dynamic scene (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random choice")


def run(args) -> int:
    from experiments.report import claims_markdown, table1_markdown
    from experiments.reproduce import ReproduceConfig, reproduce

    config = ReproduceConfig(out=args.out, scale=args.scale, trials=args.trials,
                             dynamic_frames=args.frames,
                             wt_values=tuple(range(1, args.max_wt + 1)),
                             scene_static=args.scene, scene_dynamic=args.dynamic_scene,
                             seed=args.seed)
    result = reproduce(config)
    print(table1_markdown(result["table"]))
    print(claims_markdown(result["claims"]))
    print(f"report: {args.out}/report.html  ({result['elapsed_s']:.1f} s)")
    return 0
