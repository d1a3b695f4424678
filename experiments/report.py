"""Table I in the paper's layout, the computed claims, and a self-contained ``report.html``.

Everything here works on the plain dictionaries that :mod:`experiments.reproduce` writes to
``table1.json``; nothing is typed in by hand.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from sim.formats import atomic_write_text

PATTERN_LABELS = {"snb": "SNB", "random": "RAND", "gray": "GRAY"}

# Thresholds of the claims, fixed before any run (see README "Claims"). "Correct" is the share
# of evaluated pixels with an estimate within 1 px, i.e. 1 - Middlebury's totbad at 1.0 px.
FAIL_CORRECT = 0.5          # a pattern "fails": fewer than half the evaluated pixels correct
CLEAN_RELATIVE = 0.9        # "clean": at least 90 % of SNB's correct share at w_t = 3
COVERAGE_GAIN = 2.0         # single-shot "multiplies" passive coverage: at least 2x
OFFBASELINE_DROP = 0.10     # single-shot loses >= 10 points of correct pixels on the side wall
OFFBASELINE_STABLE = 0.05   # while space-time SNB changes by < 5 points


def correct_fraction(cell: Mapping) -> float:
    """Fraction of evaluated pixels estimated within 1 px: ``1 - totbad_1_0``."""
    return 1.0 - float(cell["totbad_1_0"])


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


def _rms_cov(cell: Mapping) -> str:
    return f"{format_number(cell['rms'])} ({format_percent(cell['coverage'])})"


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
        static = [table["static"][p][str(wt)] for p in patterns]
        dynamic = [table["dynamic"][p][str(wt)] for p in patterns]
        rows.append([str(wt)] + [_rms_cov(c) for c in static]
                    + [format_number(c["stddev"], 3) for c in static]
                    + [_rms_cov(c) for c in dynamic])
    return header, rows


def correct_rows(table: Mapping) -> tuple[list[str], list[list[str]]]:
    """Share of evaluated pixels within 1 px of the GT (holes count as wrong), per w_t:
    static, dynamic (whole mask) and dynamic on the moving region."""
    patterns = list(table["meta"]["patterns"])
    names = [PATTERN_LABELS.get(p, p) for p in patterns]
    header = (["w_t"] + [f"static {n}" for n in names] + [f"dynamic {n}" for n in names]
              + [f"dynamic moving {n}" for n in names])
    rows = []
    for wt in table["meta"]["wt_values"]:
        cells = [table["static"][p][str(wt)] for p in patterns]
        dyn = [table["dynamic"][p][str(wt)] for p in patterns]
        rows.append([str(wt)] + [format_percent(correct_fraction(c)) for c in cells]
                    + [format_percent(correct_fraction(c)) for c in dyn]
                    + [format_percent(correct_fraction(c["moving_region"])) for c in dyn])
    return header, rows


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---:" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def table1_markdown(table: Mapping) -> str:
    """Table I and the correct-pixel table as GitHub markdown, with captions."""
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
    return (caption + "\n\n" + _markdown(*table1_rows(table)) + "\n" + caption2 + "\n\n"
            + _markdown(*correct_rows(table)))


def _claim(name: str, statement: str, held: bool, numbers: Mapping) -> dict:
    return {"name": name, "statement": statement, "held": bool(held), "numbers": dict(numbers)}


def compute_claims(table: Mapping, fig1: Mapping | None = None,
                   offbaseline: Mapping | None = None) -> list[dict]:
    """The paper's claims, each decided from the measured numbers."""
    static, dynamic = table["static"], table["dynamic"]
    wts = {int(w) for w in static["snb"]}
    claims = []
    if not {3, 6} <= wts:
        raise ValueError(f"the claims compare w_t = 3 and w_t = 6; the table has w_t = "
                         f"{sorted(wts)} (run with --max-wt 6 or more)")

    snb3, rand3, gray3 = static["snb"]["3"], static["random"]["3"], static["gray"]["3"]
    c_snb, c_rand, c_gray = map(correct_fraction, (snb3, rand3, gray3))
    claims.append(_claim(
        "snb_beats_rand_wt3",
        "Static, w_t = 3: SNB has a lower RMS and more correct pixels than RAND.",
        snb3["rms"] < rand3["rms"] and c_snb > c_rand,
        {"snb_rms": snb3["rms"], "rand_rms": rand3["rms"],
         "snb_correct": c_snb, "rand_correct": c_rand}))
    claims.append(_claim(
        "gray_fails_wt3",
        f"Static, w_t = 3: GRAY fails (fewer than {FAIL_CORRECT:.0%} of evaluated pixels "
        "within 1 px): 6 bit planes cannot be told apart in 3 frames.",
        c_gray < FAIL_CORRECT,
        {"gray_correct": c_gray, "gray_rms": gray3["rms"], "threshold": FAIL_CORRECT}))

    gray6 = static["gray"]["6"]
    c_gray6 = correct_fraction(gray6)
    claims.append(_claim(
        "gray_clean_wt6",
        f"Static, w_t = 6: GRAY is clean (at least {CLEAN_RELATIVE:.0%} of SNB's correct "
        "fraction at w_t = 3).",
        c_gray6 >= CLEAN_RELATIVE * c_snb,
        {"gray_correct_wt6": c_gray6, "snb_correct_wt3": c_snb, "relative": CLEAN_RELATIVE}))

    # Motion artifacts live where the scene moves: the dynamic claims are scored on the
    # moving region (evaluated pixels whose GT changes within the largest temporal window).
    snb_dyn = {int(w): correct_fraction(c["moving_region"]) for w, c in dynamic["snb"].items()}
    hi = max(snb_dyn)
    mid = (3 + hi) // 2
    grows = snb_dyn[3] > snb_dyn[mid] > snb_dyn[hi]
    claims.append(_claim(
        "dynamic_error_grows_with_wt",
        f"Dynamic, moving region: SNB's share of wrong or missing pixels grows with w_t "
        f"(3 < {mid} < {hi}).",
        grows,
        {f"snb_wrong_or_missing_wt{w}": 1.0 - snb_dyn[w] for w in wts}))

    best = {p: max(correct_fraction(c["moving_region"]) for c in dynamic[p].values())
            for p in dynamic}
    claims.append(_claim(
        "snb_wins_dynamic",
        "Dynamic, moving region: SNB's best w_t gives more correct pixels than any w_t of "
        "RAND or GRAY.",
        best["snb"] > max(v for p, v in best.items() if p != "snb"),
        {f"{p}_best_correct": v for p, v in best.items()}))

    if fig1 is not None:
        passive, active = fig1["passive"]["coverage"], fig1["single_shot"]["coverage"]
        gain = active / passive if passive > 0 else math.inf
        claims.append(_claim(
            "single_shot_multiplies_coverage",
            f"Fig. 1: block stereo with the single-shot SNB pattern covers at least "
            f"{COVERAGE_GAIN:g}x the pixels that passive block stereo covers.",
            gain >= COVERAGE_GAIN,
            {"passive_coverage": passive, "single_shot_coverage": active, "gain": gain}))

    if offbaseline is not None:
        on, off = offbaseline["on_baseline"], offbaseline["off_baseline"]
        ss_drop = correct_fraction(on["single_shot"]) - correct_fraction(off["single_shot"])
        st_change = abs(correct_fraction(on["spacetime"]) - correct_fraction(off["spacetime"]))
        claims.append(_claim(
            "off_baseline_breaks_single_shot",
            "Projector off the baseline: on the wall facing sideways the single-shot pattern "
            f"loses at least {OFFBASELINE_DROP:.0%} of correct pixels, space-time SNB changes "
            f"by less than {OFFBASELINE_STABLE:.0%}.",
            ss_drop >= OFFBASELINE_DROP and st_change < OFFBASELINE_STABLE,
            {"single_shot_correct_on": correct_fraction(on["single_shot"]),
             "single_shot_correct_off": correct_fraction(off["single_shot"]),
             "spacetime_correct_on": correct_fraction(on["spacetime"]),
             "spacetime_correct_off": correct_fraction(off["spacetime"])}))
    return claims


def claims_markdown(claims: Sequence[Mapping]) -> str:
    """The claims as a markdown list: held / did not hold, with the numbers."""
    lines = []
    for c in claims:
        mark = "held" if c["held"] else "DID NOT HOLD"
        nums = ", ".join(f"{k} = {format_number(v, 3)}" for k, v in c["numbers"].items())
        lines.append(f"- **{mark}**: {c['statement']} ({nums})")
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
                      notes: Sequence[str] = ()) -> Path:
    """Write ``report.html``: Table I, the claims, extra tables and the figures.

    ``figures`` are (relative image path, caption) pairs, relative to the report's folder, so
    the page opens from disk with no server.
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
        "<h2>Claims (computed from the numbers)</h2><ul>",
    ]
    for c in claims:
        cls, mark = ("held", "held") if c["held"] else ("failed", "did not hold")
        nums = ", ".join(f"{html.escape(k)} = {format_number(v, 3)}"
                         for k, v in c["numbers"].items())
        parts.append(f"<li><span class='{cls}'>{mark}</span>: {html.escape(c['statement'])}"
                     f" <small>({nums})</small></li>")
    parts.append("</ul><h2>Table I</h2>")
    parts.append(_html_table(header, rows))
    parts.append("<p>Evaluated pixels within 1 px of the GT (%, holes count as wrong); "
                 "'moving' = pixels whose GT changes within the largest temporal window.</p>")
    parts.append(_html_table(*correct_rows(table)))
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
