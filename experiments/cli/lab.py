"""`activestereo lab`: the teaching labs (list, run, export as a notebook) and the window /
temporal sweeps."""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from experiments.cli.argument_types import (
    file_stem,
    from_parser,
    integer_list,
    non_negative_int,
    positive_int,
    range_text,
)
from experiments.cli.common import (
    ENVIRONMENT,
    CommandError,
    input_file,
    input_folder,
    output_file,
    output_folder,
    reading,
    writing,
)

HELP = ("the teaching labs: list them, run one headless (checking its exercises), export one "
        "as a notebook (teacher or student version), grade a student's notebook; the window "
        "and temporal sweeps")

SIZES = ("test", "class")


def _names(text: str) -> tuple[str, ...]:
    values = tuple(v.strip() for v in text.split(",") if v.strip())
    if not values:
        raise ValueError(f"must be comma-separated names like sad,census, got {text!r}")
    return values


def _window_2d(text: str) -> tuple[int, int]:
    try:
        parts = tuple(int(p) for p in text.lower().split("x"))
    except ValueError:
        parts = ()
    if len(parts) != 2 or any(p < 1 or p % 2 == 0 for p in parts):
        raise ValueError(f"must look like 5x3 (odd x by odd y, px), got {text!r}")
    return parts


def add_arguments(parser) -> None:
    from experiments.labs import LABS

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.description = textwrap.fill(HELP, 88)
    listing = "\n".join(f"  {i.number}  {i.title}" + ("" if i.available else
                                                      f" (not yet available: needs {i.needs})")
                        for i in LABS)
    parser.epilog = (f"labs:\n{listing}\n\nexamples:\n"
                     "  activestereo lab list\n"
                     "  activestereo lab run 1 --size test --out lab-output/lab01\n"
                     "  activestereo lab export 1 --student --ipynb lab01_student.ipynb\n"
                     "  activestereo lab sweep window data/table-snb --out sweeps/\n"
                     "  activestereo lab sweep temporal data/static-snb data/static-gray "
                     "--wt 1-6 --out sweeps/")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    actions.add_parser("list", help="the labs, what each teaches, and which are available",
                       description="the labs, what each teaches, and which are available")

    run = actions.add_parser(
        "run", help="run lab N headless: its exercises' checks and figures",
        description="Run lab N's teacher version headless (a separate Python process, "
                    "matplotlib's Agg backend) and report the checks that passed. Its figures, "
                    "lab.json (the checks and figures) and run.log (everything it printed) go "
                    "to --out.")
    run.add_argument("number", type=positive_int, metavar="N", help="the lab's number (lab list)")
    run.add_argument("--size", choices=SIZES, default="class",
                     help="image sizes: 'test' (small, seconds) or 'class' (the classroom's, "
                          "default)")
    run.add_argument("--out", default=None, metavar="DIR",
                     help="folder for the figures (default lab-output/<lab>, created)")

    export = actions.add_parser(
        "export", help="write lab N as a notebook (.ipynb) or percent script (.py)",
        description="Write lab N as a Jupyter notebook (--ipynb FILE, no outputs) or as a "
                    "jupytext percent-format script (--py FILE): the teacher's version with "
                    "the answers, or with --student the version without them (each answer "
                    "replaced by '# YOUR CODE HERE' and a placeholder that makes its check "
                    "fail with a message naming the exercise).")
    export.add_argument("number", type=positive_int, metavar="N", help="the lab's number")
    export.add_argument("--student", action="store_true",
                        help="the student version (no answers)")
    form = export.add_mutually_exclusive_group()
    form.add_argument("--ipynb", default=None, metavar="FILE",
                      help="the notebook to write (default <lab>.ipynb or <lab>_student.ipynb "
                           "in the current folder)")
    form.add_argument("--py", default=None, metavar="FILE",
                      help="the percent-format script to write instead of a notebook")

    check = actions.add_parser(
        "check", help="grade a student's notebook: one line per exercise, exit 1 unless all "
                      "pass",
        description="Run a student's lab notebook (activestereo lab export N --student, "
                    "filled in) headless in a separate Python, every code cell in order; a "
                    "cell that fails does not stop the later exercises. Prints one line per "
                    "exercise (passed, failed with the first error, or not answered) and the "
                    "written answers still open; exit status 0 only when every exercise "
                    "passed (1 otherwise), so an autograder or CI job can use it; --json "
                    "writes the scores.")
    check.add_argument("notebook", metavar="NOTEBOOK.ipynb", help="the student's notebook")
    check.add_argument("--size", choices=SIZES, default="class",
                       help="image sizes: 'test' (small, seconds) or 'class' (the classroom's, "
                            "default)")
    check.add_argument("--out", default=None, metavar="DIR",
                       help="folder for the notebook's figures and lab.json (default "
                            "lab-output/check-<notebook name>)")
    check.add_argument("--json", default=None, metavar="FILE",
                       help="also write the grade as JSON (per exercise: status, score 0/1, "
                            "checks passed, first error)")
    check.add_argument("--timeout", type=positive_int, default=900, metavar="S",
                       help="stop a notebook that runs longer than S seconds (default 900)")

    sweep = actions.add_parser(
        "sweep", help="window or temporal-window sweeps of one or more datasets",
        description="Sweep the window of block stereo ('window') or the temporal window of "
                    "space-time stereo ('temporal') on dataset folders; several datasets "
                    "(e.g. two patterns) are overlaid on one plot.")
    kinds = sweep.add_subparsers(dest="sweep", required=True, metavar="KIND")
    w = kinds.add_parser(
        "window", help="block stereo: every window size x matching cost",
        description="Block stereo (L/R check 1 px, sub-pixel) on one frame of each dataset for "
                    "every square window and cost. Writes NAME.csv (one row per dataset, cost "
                    "and window: time in ms after a warm-up call, coverage, bad-1/2, RMS, "
                    "average error of the evaluated mask), NAME.png (coverage and "
                    "bad-1 against the window, titled with the datasets and fixed settings) and "
                    "NAME_maps.png (ground truth and the disparity map of every setting).")
    t = kinds.add_parser(
        "temporal", help="space-time stereo: every temporal window w_t of --wt",
        description="Space-time stereo (window WxH x w_t, L/R check 1 px, sub-pixel) on frames "
                    "0..w_t-1 of each dataset for every w_t of --wt, scored against frame 0's "
                    "ground truth; every dataset needs as many frames as the largest w_t. "
                    "Writes NAME.csv, NAME.png and NAME_maps.png as 'window' does.")
    for p in (w, t):
        p.add_argument("datasets", nargs="+", metavar="DATASET",
                       help="dataset folder(s) with ground truth (activestereo render); two or "
                            "more are overlaid on one plot")
        p.add_argument("--out", required=True, metavar="DIR",
                       help="output folder (created)")
        p.add_argument("--max-disp", type=positive_int, default=None, metavar="N",
                       help="disparities d < N are searched (default: calib.txt ndisp)")
    w.add_argument("--window", type=integer_list(1, odd=True, example="3,5,9 or 3-15"),
                   default=(3, 5, 7, 9, 11, 15), metavar="LIST",
                   help="odd square window sizes in px, a list or range (default "
                        "3,5,7,9,11,15)")
    w.add_argument("--cost", type=from_parser(_names), default=("sad", "ssd", "zncc", "census"),
                   metavar="LIST",
                   help="matching costs (default sad,ssd,zncc,census; census fits windows of "
                        "at most 65 pixels, larger ones are skipped)")
    w.add_argument("--frame", type=non_negative_int, default=0, metavar="F",
                   help="the frame matched (default 0)")
    w.add_argument("--name", default="window_sweep", type=file_stem,
                   help="file name stem (window_sweep)")
    t.add_argument("--wt", type=integer_list(1), default=tuple(range(1, 8)), metavar="LIST",
                   help="temporal windows in frames, a list or range (default 1-7); the "
                        "datasets need as many frames as the largest")
    t.add_argument("--window", type=from_parser(_window_2d), default=(5, 3), metavar="WxH",
                   help="spatial window WxH in px (default 5x3, the paper's)")
    t.add_argument("--cost", type=from_parser(_names), default=("sad",), metavar="LIST",
                   help="matching costs (default sad, the paper's)")
    t.add_argument("--name", default="temporal_sweep", type=file_stem,
                   help="file name stem (temporal_sweep)")


# ---------------------------------------------------------------------------------------------
# list
# ---------------------------------------------------------------------------------------------

def _list() -> int:
    from experiments.labs import LABS

    width = max(len(i.title) for i in LABS)
    print(f"{'lab':>3}  {'title':<{width}}  what it teaches")
    for i in LABS:
        what = i.teaches if i.available else f"not yet available (needs {i.needs}): {i.teaches}"
        print(f"{i.number:>3}  {i.title:<{width}}  {what}")
    print("run one: activestereo lab run N [--size test|class] [--out DIR]; as a notebook: "
          "activestereo lab export N [--student] --ipynb FILE")
    return 0


def _available_lab(number: int):
    from experiments.labs import LABS, get_lab

    info = get_lab(number)
    if not info.available:
        ready = ", ".join(str(i.number) for i in LABS if i.available)
        raise CommandError(f"lab {number} ({info.title}) is not yet available: it needs "
                           f"{info.needs}; run one of {ready}")
    return info


# ---------------------------------------------------------------------------------------------
# run
# ---------------------------------------------------------------------------------------------


def _run(args) -> int:
    from experiments.labs.runner import run_lab
    from sim.io import atomic_write_text

    info = _available_lab(args.number)
    out = output_folder("--out", args.out or Path("lab-output") / info.slug)
    out.mkdir(parents=True, exist_ok=True)
    print(f"lab {info.number}: {info.title} (size {args.size}; figures into {out})", flush=True)
    done = run_lab(info.path, args.size, out, echo=lambda line: print(f"  {line}", end="",
                                                                     flush=True))
    log = out / "run.log"
    with writing("--out", log):
        atomic_write_text(log, done.stdout + ("\n--- stderr ---\n" + done.stderr
                                              if done.stderr else ""))
    passed = done.record.get("checks_passed", [])
    if not done.passed:
        raise CommandError(f"lab {info.number} failed after {len(passed)} passed checks "
                           f"(exit status {done.status}): {done.error}; the whole output is in "
                           f"{log}", ENVIRONMENT)
    figures = done.record.get("figures", [])
    print(f"lab {info.number} passed: all {len(passed)} checks; {len(figures)} figures in {out} "
          f"({', '.join(figures)}); {done.seconds:.1f} s; log {log}")
    return 0


# ---------------------------------------------------------------------------------------------
# export
# ---------------------------------------------------------------------------------------------

def _export(args) -> int:
    from experiments.labs.source import notebook_json, student_text, teacher_text
    from sim.io import atomic_write_text

    info = _available_lab(args.number)
    stem = f"{info.slug}{'_student' if args.student else ''}"
    option, out, default = (("--py", Path(args.py), f"{stem}.py") if args.py else
                            ("--ipynb", Path(args.ipynb or f"{stem}.ipynb"), f"{stem}.ipynb"))
    suffix = option.lstrip("-")
    if out.suffix.lower() != f".{suffix}" and not out.is_dir():
        raise CommandError(f"{option} {out}: pass a file ending in .{suffix} (a "
                           f"{'notebook' if suffix == 'ipynb' else 'percent-format script'})")
    output_file(option, out, default)
    with reading(info.path):
        text = info.path.read_text(encoding="utf-8")
    version = student_text(text, info.path.name) if args.student else teacher_text(
        text, info.path.name)
    body = version if args.py else notebook_json(version)
    with writing(option, out):
        atomic_write_text(out, body)
    kind = "student version (no answers)" if args.student else "teacher version (answers)"
    form = "percent-format script" if args.py else "notebook"
    print(f"wrote {out}: lab {info.number} ({info.title}), {kind}, as a {form}")
    return 0


# ---------------------------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------------------------

def _print_rows(rows: list[dict]) -> None:
    for r in rows:
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in r.items()))


def _sweep(args) -> int:
    import stereo
    from experiments.labs import sweeps as lib
    from sim.dataset import load_dataset

    for cost in args.cost:
        if cost not in stereo.COSTS:
            raise CommandError(f"unknown --cost {cost!r}; pass some of "
                               f"{', '.join(stereo.COSTS)}")
    for path in args.datasets:
        input_folder(path, "dataset")
    out = output_folder("--out", args.out)
    loaded = []
    for path in args.datasets:
        with reading(path):
            frames = args.frame + 1 if args.sweep == "window" else None
            loaded.append(load_dataset(path, frames=frames, require_gt=True))
    if args.sweep == "temporal":
        most = max(args.wt)
        for ds in loaded:
            if ds.n_frames < most:
                fits = range_text([w for w in args.wt if w <= ds.n_frames]) or "1"
                raise CommandError(
                    f"--wt {range_text(args.wt)} needs {most} frames, but {ds.path} has "
                    f"{ds.n_frames}; pass --wt {fits}, or render the dataset with more "
                    f"frames (activestereo render ... --frames {most})")
    results = []
    for ds in loaded:
        if args.sweep == "window":
            results.append(lib.window_sweep(ds, args.window, args.cost,
                                            max_disp=args.max_disp, frame=args.frame))
        else:
            results.append(lib.temporal_sweep(ds, args.wt, args.window, costs=args.cost,
                                              max_disp=args.max_disp))
    with writing("--out", out, whole=False):
        paths = lib.write_sweep(results, out, args.name)
    _print_rows([r for s in results for r in s.rows])
    print("times: one call after a warm-up call with the same settings (numba's first call "
          "compiles or loads its kernels)")
    print(f"wrote {paths['csv']}, {paths['png']} and {paths['maps']}")
    return 0


def _check(args) -> int:
    from experiments.labs.grading import NotebookError, grade_notebook
    from sim.io import write_json

    path = input_file(args.notebook, "notebook .ipynb")
    if args.json:
        output_file("--json", args.json, "grade.json")
    out = output_folder("--out", args.out or Path("lab-output") / f"check-{path.stem}")
    print(f"checking {path} (size {args.size}; figures into {out})", flush=True)
    try:
        grade = grade_notebook(path, size=args.size, out=out, timeout_s=args.timeout)
    except NotebookError as exc:
        raise CommandError(str(exc)) from None
    if grade["setup_error"]:
        print(f"  setup (before the first exercise) failed: {grade['setup_error']}")
    for e in grade["exercises"]:
        what = {"passed": f"passed ({len(e['checks'])} checks)", "failed":
                f"FAILED: {e['error']}", "not answered": f"not answered: {e['error']}"}
        print(f"  exercise {e['number']} ({e['title']}): {what[e['status']]}")
    q = grade["questions"]
    if q["asked"]:
        print(f"  written answers: {q['asked'] - q['open']} of {q['asked']} questions answered "
              "(read them: they are not graded here)")
    scored = sum(e["score"] for e in grade["exercises"])
    print(f"{scored} of {len(grade['exercises'])} exercises passed ({grade['seconds']:.1f} s)")
    if args.json:
        with writing("--json", args.json):
            write_json(args.json, grade)
    return 0 if grade["passed"] else 1


def run(args) -> int:
    if args.action == "list":
        return _list()
    if args.action == "check":
        return _check(args)
    if args.action == "run":
        return _run(args)
    if args.action == "export":
        return _export(args)
    return _sweep(args)
