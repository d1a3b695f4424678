"""Table I in the paper's layout, the computed claims, and the reproduction's report.

:func:`write_reproduction_report` presents what :func:`experiments.paper.reproduce.reproduce`
computed: it decides the claims, draws the summary figures (:mod:`experiments.paper.figures`) and
writes table1.json, table1.md, claims.md and a self-contained report.html, also for a partial
run (the missing parts named). Everything here works on the plain dictionaries of
``table1.json``; nothing is typed in by hand.
"""

from __future__ import annotations

import html
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.evaluation.metrics import correct_fraction
from experiments.paper import figures
from experiments.paper.figures import FIG9_WT_VALUES, PATTERN_LABELS
from experiments.paper.penalty_plot import write_penalty_plot
from sim.io import atomic_write_text, write_json

MISSING_CELL = "missing"  # a table cell whose stage did not finish

# Thresholds of the claims, fixed before any run (see README "Claims"). "Correct" is the share
# of evaluated pixels with an estimate within 1 px, i.e. 1 - Middlebury's totbad at 1.0 px.
FAIL_CORRECT = 0.5          # a pattern "fails": fewer than half the evaluated pixels correct
CLEAN_RELATIVE = 0.9        # "clean": at least 90 % of SNB's correct share at w_t = 3
COVERAGE_GAIN = 2.0         # single-shot "multiplies" passive coverage: at least 2x
OFFBASELINE_DROP = 0.10     # single-shot loses >= 10 points of correct pixels on the side wall
OFFBASELINE_STABLE = 0.05   # while space-time SNB changes by < 5 points

# The temporal windows the claims compare: SNB's short window, where RAND and GRAY are
# expected to fall behind, and the window at which GRAY's 6 planes are all seen.
SHORT_WT = 3
GRAY_CLEAN_WT = 6
CLAIM_WT_VALUES = (SHORT_WT, GRAY_CLEAN_WT)
STATIC_CLAIMS = ("snb_beats_rand_wt3", "gray_fails_wt3", "gray_clean_wt6")
DYNAMIC_CLAIMS = ("dynamic_error_grows_with_wt", "snb_wins_dynamic")
FIG1_CLAIM = "single_shot_multiplies_coverage"
OFFBASELINE_CLAIM = "off_baseline_breaks_single_shot"


def required_wt_values() -> dict[str, tuple[int, ...]]:
    """{what: the temporal windows (frames) it reads}: the claims and Fig. 9. A run must
    compute every one of them."""
    return {"the claims": tuple(CLAIM_WT_VALUES), "Fig. 9": tuple(FIG9_WT_VALUES)}


def format_number(value, digits: int = 2) -> str:
    """``value`` with ``digits`` decimals; "-" for None, "inf"/"nan" spelled out."""
    if value is None:
        return "-"
    v = float(value)
    if math.isinf(v):
        return "inf"
    if math.isnan(v):
        return "nan"
    return f"{v:.{digits}f}"


def format_percent(value) -> str:
    """A fraction in [0, 1] as a percentage with one decimal; "-" for None."""
    return "-" if value is None else f"{100.0 * float(value):.1f}"


def _rms_cov(cell: Mapping | None) -> str:
    if cell is None:
        return MISSING_CELL
    return f"{format_number(cell['rms'])} ({format_percent(cell['coverage'])})"


def _cells(section: Mapping, patterns: Sequence[str], wt) -> list[Mapping | None]:
    """The cells of ``wt`` for each pattern; None for a pattern the section lacks."""
    return [section[p][str(wt)] if p in section else None for p in patterns]


def table1_rows(table: Mapping) -> tuple[list[str], list[list[str]]]:
    """Table I in the paper's layout: one row per w_t; RMS (static), stddev (static), RMS
    (dynamic) per pattern, with the coverage (%) beside each RMS in brackets."""
    patterns = list(table["meta"]["patterns"])
    names = [PATTERN_LABELS.get(p, p) for p in patterns]
    header = (["w_t"] + [f"RMS static {n} (cov%)" for n in names]
              + [f"stddev static {n}" for n in names]
              + [f"RMS dynamic {n} (cov%)" for n in names])
    rows = []
    for wt in table["meta"]["wt_values"]:
        static = _cells(table["static"], patterns, wt)
        dynamic = _cells(table["dynamic"], patterns, wt)
        rows.append([str(wt)] + [_rms_cov(c) for c in static]
                    + [MISSING_CELL if c is None else format_number(c["stddev"], 3)
                       for c in static]
                    + [_rms_cov(c) for c in dynamic])
    return header, rows


def correct_rows(table: Mapping) -> tuple[list[str], list[list[str]]]:
    """Share of evaluated pixels within 1 px of the GT (holes count as wrong), per w_t:
    static, dynamic (whole mask) and dynamic on the moving region."""
    patterns = list(table["meta"]["patterns"])
    names = [PATTERN_LABELS.get(p, p) for p in patterns]
    header = (["w_t"] + [f"static {n}" for n in names] + [f"dynamic {n}" for n in names]
              + [f"dynamic moving {n}" for n in names])
    def pct(cell):
        return MISSING_CELL if cell is None else format_percent(correct_fraction(cell))

    rows = []
    for wt in table["meta"]["wt_values"]:
        cells = _cells(table["static"], patterns, wt)
        dyn = _cells(table["dynamic"], patterns, wt)
        rows.append([str(wt)] + [pct(c) for c in cells] + [pct(c) for c in dyn]
                    + [pct(None if c is None else c["moving_region"]) for c in dyn])
    return header, rows


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---:" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def missing_lines(missing: Sequence[Mapping]) -> list[str]:
    """One line per missing part of a partial run: "what: why"."""
    return [f"{m['what']}: {m['reason']}" for m in missing]


def _missing_markdown(missing: Sequence[Mapping]) -> str:
    if not missing:
        return ""
    return ("**Incomplete run**: these parts are missing (cells marked "
            f"\"{MISSING_CELL}\"); rerun `activestereo reproduce` with the same options to "
            "compute them (finished stages are reused).\n\n"
            + "".join(f"- {line}\n" for line in missing_lines(missing)) + "\n")


def table1_markdown(table: Mapping, missing: Sequence[Mapping] = ()) -> str:
    """Table I and the correct-pixel table as GitHub markdown, with captions; a partial run's
    ``missing`` parts ({"what", "reason"} dicts) are listed first."""
    meta = table["meta"]
    caption = (
        f"RMS disparity error (px) of the estimated pixels against rendered ground truth on "
        f"`{meta['scene_static']}` (static) and `{meta['scene_dynamic']}` (dynamic, stop "
        f"motion), {meta['resolution']}, mask: {meta['mask']}; coverage in brackets. stddev = "
        f"average per-pixel standard deviation of disparity (px) over {meta['trials']} "
        f"captures with independent sensor noise. Engine: {meta['engine']}. "
        f"{meta['aggregation']}."
    )
    caption2 = ("Evaluated pixels with an estimate within 1 px of the GT (%, holes count as "
                "wrong); 'moving' = evaluated pixels whose GT changes within the largest "
                "temporal window.")
    return (_missing_markdown(missing) + caption + "\n\n" + _markdown(*table1_rows(table))
            + "\n" + caption2 + "\n\n" + _markdown(*correct_rows(table)))


def _claim(name: str, statement: str, held: bool, numbers: Mapping) -> dict:
    return {"name": name, "statement": statement, "held": bool(held), "numbers": dict(numbers)}


def _check_claim_windows(section: Mapping, name: str) -> set[int]:
    """The w_t values of ``section`` (SNB's); ValueError unless it has CLAIM_WT_VALUES."""
    wts = {int(w) for w in section["snb"]}
    if not set(CLAIM_WT_VALUES) <= wts:
        raise ValueError(f"the claims compare w_t = "
                         f"{' and w_t = '.join(str(w) for w in CLAIM_WT_VALUES)}; the {name} "
                         f"table has w_t = {sorted(wts)}")
    return wts


def static_claims(static: Mapping) -> list[dict]:
    """The static claims (STATIC_CLAIMS) from Table I's static section."""
    _check_claim_windows(static, "static")
    short, clean = str(SHORT_WT), str(GRAY_CLEAN_WT)
    snb3, rand3, gray3 = static["snb"][short], static["random"][short], static["gray"][short]
    c_snb, c_rand, c_gray = map(correct_fraction, (snb3, rand3, gray3))
    claims = [_claim(
        "snb_beats_rand_wt3",
        f"Static, w_t = {SHORT_WT}: SNB has a lower RMS and more correct pixels than RAND.",
        snb3["rms"] < rand3["rms"] and c_snb > c_rand,
        {"snb_rms": snb3["rms"], "rand_rms": rand3["rms"],
         "snb_correct": c_snb, "rand_correct": c_rand})]
    claims.append(_claim(
        "gray_fails_wt3",
        f"Static, w_t = {SHORT_WT}: GRAY fails (fewer than {FAIL_CORRECT:.0%} of evaluated "
        "pixels within 1 px): 6 bit planes cannot be told apart in 3 frames.",
        c_gray < FAIL_CORRECT,
        {"gray_correct": c_gray, "gray_rms": gray3["rms"], "threshold": FAIL_CORRECT}))

    gray6 = static["gray"][clean]
    c_gray6 = correct_fraction(gray6)
    claims.append(_claim(
        "gray_clean_wt6",
        f"Static, w_t = {GRAY_CLEAN_WT}: GRAY is clean (at least {CLEAN_RELATIVE:.0%} of "
        f"SNB's correct fraction at w_t = {SHORT_WT}).",
        c_gray6 >= CLEAN_RELATIVE * c_snb,
        {"gray_correct_wt6": c_gray6, "snb_correct_wt3": c_snb, "relative": CLEAN_RELATIVE}))
    return claims


def dynamic_claims(dynamic: Mapping) -> list[dict]:
    """The dynamic claims (DYNAMIC_CLAIMS) from Table I's dynamic section."""
    wts = _check_claim_windows(dynamic, "dynamic")
    # Motion artifacts live where the scene moves: the dynamic claims are scored on the
    # moving region (evaluated pixels whose GT changes within the largest temporal window).
    snb_dyn = {int(w): correct_fraction(c["moving_region"]) for w, c in dynamic["snb"].items()}
    hi = max(snb_dyn)
    mid = (SHORT_WT + hi) // 2
    grows = snb_dyn[SHORT_WT] > snb_dyn[mid] > snb_dyn[hi]
    claims = [_claim(
        "dynamic_error_grows_with_wt",
        f"Dynamic, moving region: SNB's share of wrong or missing pixels grows with w_t "
        f"({SHORT_WT} < {mid} < {hi}).",
        grows,
        {f"snb_wrong_or_missing_wt{w}": 1.0 - snb_dyn[w] for w in wts})]

    best = {p: max(correct_fraction(c["moving_region"]) for c in dynamic[p].values())
            for p in dynamic}
    claims.append(_claim(
        "snb_wins_dynamic",
        "Dynamic, moving region: SNB's best w_t gives more correct pixels than any w_t of "
        "RAND or GRAY.",
        best["snb"] > max(v for p, v in best.items() if p != "snb"),
        {f"{p}_best_correct": v for p, v in best.items()}))
    return claims


def fig1_claim(fig1: Mapping) -> dict:
    """The Fig. 1 claim (single-shot coverage gain) from the fig1 stage's numbers."""
    passive, active = fig1["passive"]["coverage"], fig1["single_shot"]["coverage"]
    gain = active / passive if passive > 0 else math.inf
    return _claim(
        "single_shot_multiplies_coverage",
        f"Fig. 1: block stereo with the single-shot SNB pattern covers at least "
        f"{COVERAGE_GAIN:g}x the pixels that passive block stereo covers.",
        gain >= COVERAGE_GAIN,
        {"passive_coverage": passive, "single_shot_coverage": active, "gain": gain})


def offbaseline_claim(offbaseline: Mapping) -> dict:
    """The off-baseline claim from the offbaseline stage's numbers."""
    on, off = offbaseline["on_baseline"], offbaseline["off_baseline"]
    ss_drop = correct_fraction(on["single_shot"]) - correct_fraction(off["single_shot"])
    st_change = abs(correct_fraction(on["spacetime"]) - correct_fraction(off["spacetime"]))
    return _claim(
        "off_baseline_breaks_single_shot",
        "Projector off the baseline: on the wall facing sideways the single-shot pattern "
        f"loses at least {OFFBASELINE_DROP:.0%} of correct pixels, space-time SNB changes "
        f"by less than {OFFBASELINE_STABLE:.0%}.",
        ss_drop >= OFFBASELINE_DROP and st_change < OFFBASELINE_STABLE,
        {"single_shot_correct_on": correct_fraction(on["single_shot"]),
         "single_shot_correct_off": correct_fraction(off["single_shot"]),
         "spacetime_correct_on": correct_fraction(on["spacetime"]),
         "spacetime_correct_off": correct_fraction(off["spacetime"])})


def compute_claims(table: Mapping, fig1: Mapping | None = None,
                   offbaseline: Mapping | None = None) -> list[dict]:
    """The paper's claims, each decided from the measured numbers (ValueError if the table
    lacks the w_t values of CLAIM_WT_VALUES)."""
    claims = static_claims(table["static"]) + dynamic_claims(table["dynamic"])
    if fig1 is not None:
        claims.append(fig1_claim(fig1))
    if offbaseline is not None:
        claims.append(offbaseline_claim(offbaseline))
    return claims


def compute_available_claims(table: Mapping, fig1: Mapping | None,
                             offbaseline: Mapping | None) -> tuple[list[dict], list[dict]]:
    """The claims a partial run can decide, and those it cannot.

    A section of ``table`` that lacks one of ``meta["patterns"]``, or a None ``fig1`` /
    ``offbaseline``, leaves its claims undecided. Returns (claims, undecided) with each
    undecided entry ``{"names": [claim names], "needs": what is missing}``; a complete run
    gives the same claims as :func:`compute_claims` and no undecided entry.
    """
    patterns = list(table["meta"]["patterns"])
    claims, undecided = [], []
    for section, names, decide in (("static", STATIC_CLAIMS, static_claims),
                                   ("dynamic", DYNAMIC_CLAIMS, dynamic_claims)):
        absent = [PATTERN_LABELS.get(p, p) for p in patterns if p not in table[section]]
        if absent:
            undecided.append({"names": list(names),
                              "needs": f"the {section} results of {', '.join(absent)}"})
        else:
            claims += decide(table[section])
    for value, name, decide, needs in (
            (fig1, FIG1_CLAIM, fig1_claim, "the Fig. 1 stage"),
            (offbaseline, OFFBASELINE_CLAIM, offbaseline_claim, "the off-baseline stage")):
        if value is None:
            undecided.append({"names": [name], "needs": needs})
        else:
            claims.append(decide(value))
    return claims, undecided


def _undecided_line(entry: Mapping) -> str:
    return f"{', '.join(entry['names'])}: not decided, needs {entry['needs']}"


def claims_markdown(claims: Sequence[Mapping], undecided: Sequence[Mapping] = ()) -> str:
    """The claims as a markdown list: held / did not hold, with the numbers; then the claims
    a partial run could not decide (see :func:`compute_available_claims`)."""
    lines = []
    for c in claims:
        mark = "held" if c["held"] else "DID NOT HOLD"
        nums = ", ".join(f"{k} = {format_number(v, 3)}" for k, v in c["numbers"].items())
        lines.append(f"- **{mark}**: {c['statement']} ({nums})")
    lines += [f"- **not decided**: {_undecided_line(u)}" for u in undecided]
    return "\n".join(lines) + "\n"


def claim_changes(claims: Sequence[Mapping], other: Sequence[Mapping]) -> list[str]:
    """Names of the claims decided in both ``claims`` and ``other`` whose verdicts differ."""
    theirs = {c["name"]: c["held"] for c in other}
    return [c["name"] for c in claims if c["name"] in theirs and theirs[c["name"]] != c["held"]]


def comparison_rows(claims: Sequence[Mapping], other: Sequence[Mapping]) -> list[list[str]]:
    """[statement, this run's verdict, ``other``'s verdict ("-" if it has not decided it),
    "changed" or ""] of each of ``claims``."""
    theirs = {c["name"]: c["held"] for c in other}

    def verdict(held):
        return "-" if held is None else ("held" if held else "did not hold")

    return [[c["statement"], verdict(c["held"]), verdict(theirs.get(c["name"])),
             "changed" if c["name"] in theirs and theirs[c["name"]] != c["held"] else ""]
            for c in claims]


def comparison_markdown(claims: Sequence[Mapping], comparison: Mapping) -> str:
    """The claims of this run against those of ``comparison`` (a second run of the same
    reproduction, {"label", "folder", "claims"}) as a markdown table, changed verdicts
    marked."""
    lines = [f"## Against {comparison['label']} (`{comparison['folder']}/`)", "",
             "| claim | this run | " + comparison["label"] + " | |", "|---|---|---|---|"]
    for statement, verdict, other, changed in comparison_rows(claims, comparison["claims"]):
        mark = f"**{changed}**" if changed else ""
        lines.append(f"| {statement} | {verdict} | {other} | {mark} |")
    changed = claim_changes(claims, comparison["claims"])
    lines += ["", (f"{len(changed)} of {len(claims)} claims change: {', '.join(changed)}."
                   if changed else f"No claim changes ({len(claims)} compared).")]
    return "\n".join(lines) + "\n"


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


_CSS = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; font-size: 12px; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 3px 6px; text-align: right; }
th { background: #eee; }
.held { color: #070; font-weight: bold; } .failed { color: #b00; font-weight: bold; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figure img { max-width: 360px; border: 1px solid #ccc; }
figcaption { font-size: 12px; max-width: 360px; }
pre { background: #f6f6f6; padding: 0.5em; overflow-x: auto; }
"""


def write_report_html(path: str | Path, table: Mapping, claims: Sequence[Mapping],
                      figures: Sequence[tuple[str, str]], extra_tables: Mapping | None = None,
                      notes: Sequence[str] = (), missing: Sequence[Mapping] = (),
                      undecided: Sequence[Mapping] = (),
                      comparison: Mapping | None = None) -> Path:
    """Write ``report.html``: Table I, the claims, extra tables and the figures.

    ``figures`` are (relative image path, caption) pairs, relative to the report's folder, so
    the page opens from disk with no server. A partial run names its ``missing`` parts
    ({"what", "reason"}) at the top and its ``undecided`` claims in the claims list. A
    ``comparison`` ({"label", "folder", "table", "claims"}: the same reproduction under other
    settings) adds its claims beside these and its Table I.
    """
    meta = table["meta"]
    header, rows = table1_rows(table)
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>activestereo: reproduction of Lim 2009, Table I</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Optimized projection patterns (Lim, ICRA 2009), reproduced in simulation</h1>",
        f"<p>Scenes <code>{html.escape(meta['scene_static'])}</code> (static) and "
        f"<code>{html.escape(meta['scene_dynamic'])}</code> (dynamic), {meta['resolution']}, "
        f"engine {html.escape(meta['engine'])}, mask {html.escape(meta['mask'])}, "
        f"{html.escape(meta['aggregation'])}.</p>",
    ]
    if missing:
        parts.append("<h2 class='failed'>Incomplete run: these parts are missing</h2><ul>")
        parts += [f"<li>{html.escape(line)}</li>" for line in missing_lines(missing)]
        parts.append(f"</ul><p>Cells marked &quot;{MISSING_CELL}&quot; belong to them. Rerun "
                     "<code>activestereo reproduce</code> with the same options to compute "
                     "them (finished stages are reused).</p>")
    parts.append("<h2>Claims (computed from the numbers)</h2><ul>")
    for c in claims:
        cls, mark = ("held", "held") if c["held"] else ("failed", "did not hold")
        nums = ", ".join(f"{html.escape(k)} = {format_number(v, 3)}"
                         for k, v in c["numbers"].items())
        parts.append(f"<li><span class='{cls}'>{mark}</span>: {html.escape(c['statement'])}"
                     f" <small>({nums})</small></li>")
    parts += [f"<li><span class='failed'>not decided</span>: {html.escape(_undecided_line(u))}"
              "</li>" for u in undecided]
    parts.append("</ul><h2>Table I</h2>")
    parts.append(_html_table(header, rows))
    parts.append("<p>Evaluated pixels within 1 px of the GT (%, holes count as wrong); "
                 "'moving' = pixels whose GT changes within the largest temporal window.</p>")
    parts.append(_html_table(*correct_rows(table)))
    if comparison is not None:
        label, folder = html.escape(comparison["label"]), html.escape(comparison["folder"])
        parts.append(f"<h2>Against {label} (<a href='{folder}/report.html'>{folder}/</a>)</h2>")
        parts.append(_html_table(["claim", "this run", comparison["label"], ""],
                                 comparison_rows(claims, comparison["claims"])))
        parts.append(f"<p>Table I with {label}:</p>")
        parts.append(_html_table(*table1_rows(comparison["table"])))
        parts.append(_html_table(*correct_rows(comparison["table"])))
    for title, (thead, trows) in (extra_tables or {}).items():
        parts.append(f"<h2>{html.escape(title)}</h2>")
        parts.append(_html_table(thead, trows))
    parts.append("<h2>Figures</h2>")
    for src, caption in figures:
        parts.append(f"<figure><a href='{html.escape(src)}'><img src='{html.escape(src)}' "
                     f"alt='{html.escape(caption)}'></a><figcaption>{html.escape(caption)}"
                     "</figcaption></figure>")
    if notes:
        parts.append("<h2>Notes</h2><ul>")
        parts += [f"<li>{html.escape(n)}</li>" for n in notes]
        parts.append("</ul>")
    parts.append("</body></html>\n")
    return atomic_write_text(path, "\n".join(parts))


# --------------------------------------------------------------------------------------------
# The reproduction's report: claims, summary figures, table1.json / .md, claims.md, HTML
# --------------------------------------------------------------------------------------------

def _figure_list(out: Path, table: Mapping, fig1: Mapping | None, cloud: Mapping | None,
                 drawn: Mapping[str, str]) -> list[tuple[str, str]]:
    """(path relative to ``out``, caption) of every figure the report shows that exists."""
    static = table["static"]
    scene_cloud = table["meta"]["config"]["scene_cloud"]
    figures = []
    if "fig9" in drawn:
        figures.append((drawn["fig9"], "Fig. 9: disparity at w_t = 3, static (top) and dynamic "
                                       "(middle); bottom: dynamic at the paper's windows (SNB "
                                       "3, RAND 5, GRAY 7); GT on the left"))
    if "table1" in drawn:
        figures.append((drawn["table1"], "Table I as curves"))
    figures += [(static[p][str(SHORT_WT)]["error_map"],
                 f"Signed error, static {PATTERN_LABELS[p]}, w_t = {SHORT_WT}")
                for p in ("snb", "random", "gray") if p in static]
    if fig1 is not None:
        figures += [
            (fig1["passive"]["figure"], "Fig. 1a: passive block stereo (ambient light only)"),
            (fig1["single_shot"]["figure"], "Fig. 1b: block stereo with the single-shot SNB"),
            (fig1["single_shot"]["image"], "Left camera image with the single-shot SNB")]
    if "penalty" in drawn:
        figures.append((drawn["penalty"], "Fig. 7: penalty of each coding"))
    if cloud is not None:
        figures += [(cloud["figure"], f"Fig. 8: {scene_cloud}, SNB w_t=3, disparity"),
                    (cloud["view"], f"Fig. 8f: its point cloud, seen from the side "
                                    f"({cloud['ply']})")]
    return figures


def _extra_tables(fig1: Mapping | None, offbaseline: Mapping | None) -> dict:
    """The Fig. 1 and off-baseline tables (header, rows) of the stages that finished."""
    pct, num = format_percent, format_number
    tables = {}
    if fig1 is not None:
        rows = [[k, pct(v["coverage"]), num(v["rms"]), pct(v["bad_1_0"]),
                 pct(correct_fraction(v))] for k, v in fig1.items()]
        tables["Fig. 1: block stereo on the static scene"] = (
            ["capture", "coverage %", "RMS px", "bad1 %", "correct %"], rows)
    if offbaseline is not None:
        entries = [("on_baseline", offbaseline["on_baseline"]),
                   ("off_baseline", offbaseline["off_baseline"])]
        entries += [("sweep", e) for e in offbaseline["sweep"]]
        rows = [[tag, f"{abs(e['projector_offset_m'][1]) * 100:.0f} cm above", kind,
                 pct(e[kind]["coverage"]), num(e[kind]["rms"]),
                 pct(correct_fraction(e[kind])), str(e["sideways_pixels"])]
                for tag, e in entries for kind in ("single_shot", "spacetime")]
        tables["Projector on / off the baseline (sideways wall pixels only)"] = (
            ["rig", "projector", "engine", "coverage %", "RMS px", "correct %", "pixels"], rows)
    return tables


def stage_times_note(timings: Mapping[str, float],
                     computed_s: Mapping[str, float] | None = None) -> str:
    """"Stage times (s): static-snb 12.3, fig1 reused (computed in 4.5), ...": the time each
    stage took in this run (``timings``), and for a stage reused from an earlier run (0 in
    ``timings``, its compute time in ``computed_s``) the time it took when computed."""
    computed_s = computed_s or {}
    parts = []
    for name, seconds in timings.items():
        original = computed_s.get(name)
        if original is not None and seconds == 0.0 and original != seconds:
            parts.append(f"{name} reused (computed in {original:.1f})")
        else:
            parts.append(f"{name} {seconds:.1f}")
    return "Stage times (s): " + ", ".join(parts)


def write_reproduction_report(out: str | Path, table: Mapping, *, fig1: Mapping | None,
                              offbaseline: Mapping | None, cloud: Mapping | None,
                              disparity_range: tuple[float, float],
                              timings: Mapping[str, float], started_s: float,
                              missing: Sequence[Mapping] = (),
                              computed_s: Mapping[str, float] | None = None,
                              comparison: Mapping | None = None) -> dict:
    """Decide the claims, draw the summary figures and write the reproduction's report.

    ``table`` is Table I as :func:`experiments.paper.reproduce.reproduce` builds it (a partial run
    lacks some patterns), ``fig1`` / ``offbaseline`` / ``cloud`` the other stages' results
    (None if missing), ``disparity_range`` (px) the colour scale of Fig. 9, ``timings`` the
    stage times of this run (s, 0 for a reused stage), ``computed_s`` the time each finished
    stage took when it was computed (s; shown for the reused ones), ``started_s`` the run's
    ``time.perf_counter()`` start, ``missing`` the parts a partial run lacks ({"what",
    "reason"} dicts), ``comparison`` the same reproduction under other settings
    ({"label", "folder", "table", "claims"}: sharp optics), whose claims and Table I the
    report, claims.md and table1.md show beside these. A figure that cannot be drawn is
    added to the missing parts. Writes table1.json, table1.md, claims.md, report.html and
    figures/{fig9,table1,penalty}.png under ``out``.

    Returns {"claims", "undecided", "missing", "elapsed_s", "report"}.
    """

    out = Path(out)
    missing = list(missing)
    claims, undecided = compute_available_claims(table, fig1, offbaseline)
    complete = all(p in table[s] for s in ("static", "dynamic") for p in table["meta"]["patterns"])
    drawers = {
        "penalty": ("Fig. 7", None,
                    lambda: str(Path(write_penalty_plot(out / "figures")["png"]).relative_to(out))),
        "fig9": ("Fig. 9", None if complete else "needs every static and dynamic result",
                 lambda: figures.draw_fig9(out, table, disparity_range)),
        "table1": ("Table I as curves", None, lambda: figures.draw_table1_plot(out, table)),
    }
    drawn = {}
    for key, (what, skip, draw) in drawers.items():
        if skip is not None:
            missing.append({"what": what, "reason": f"not drawn: {skip}"})
            continue
        try:
            drawn[key] = draw()
        except Exception as exc:  # a figure's bug must not cost the rest of the report
            missing.append({"what": what, "reason": f"drawing failed: {type(exc).__name__}: "
                                                    f"{exc}"})
    document = {**table, "fig1": fig1, "offbaseline": offbaseline, "fig8f": cloud,
                "claims": claims}
    if missing or undecided:
        document.update(missing=missing, undecided_claims=undecided)
    table_md, claims_md = table1_markdown(table, missing), claims_markdown(claims, undecided)
    if comparison is not None:
        document["comparison"] = {
            "label": comparison["label"], "folder": comparison["folder"],
            "claims": list(comparison["claims"]),
            "changed_claims": claim_changes(claims, comparison["claims"])}
        claims_md += "\n" + comparison_markdown(claims, comparison)
        table_md += (f"\n## Table I with {comparison['label']} (`{comparison['folder']}/`)\n\n"
                     + table1_markdown(comparison["table"]))
    write_json(out / "table1.json", document)
    atomic_write_text(out / "table1.md", table_md)
    atomic_write_text(out / "claims.md", claims_md)

    elapsed = time.perf_counter() - started_s
    notes = [stage_times_note(timings, computed_s),
             f"Total {elapsed:.1f} s. Mitsuba variant {table['meta']['mitsuba_variant']}.",
             "Every number recomputes with `activestereo eval DATASET MAP.pfm` from the "
             "files named in table1.json (dynamic: add --frame N)."]
    report = write_report_html(out / "report.html", table, claims,
                               _figure_list(out, table, fig1, cloud, drawn),
                               extra_tables=_extra_tables(fig1, offbaseline), notes=notes,
                               missing=missing, undecided=undecided, comparison=comparison)
    return {"claims": claims, "undecided": undecided, "missing": missing, "elapsed_s": elapsed,
            "report": report}
