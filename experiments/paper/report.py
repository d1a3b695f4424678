"""The reproduction's report.

:func:`write_reproduction_report` presents what :func:`experiments.paper.reproduce.reproduce`
computed: it decides the claims, draws the summary figures (:mod:`experiments.paper.figures`) and
writes table1.json, table1.md, claims.md and a self-contained report.html, also for a partial
run (the missing parts named). Everything here works on the plain dictionaries of
``table1.json``; nothing is typed in by hand.
"""

from __future__ import annotations

import html
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.evaluation.metrics import correct_fraction
from experiments.harness.interrupts import reraise_interrupt
from experiments.paper import figures
from experiments.paper.claims import (
    SHORT_WT,
    _undecided_line,
    claim_changes,
    claims_markdown,
    comparison_markdown,
    comparison_rows,
    compute_available_claims,
)
from experiments.paper.figures import pattern_label
from experiments.paper.penalty_plot import write_penalty_plot
from experiments.paper.tables import (
    MISSING_CELL,
    correct_rows,
    format_number,
    format_percent,
    missing_lines,
    table1_markdown,
    table1_rows,
)
from sim.io import atomic_write_text, write_json


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]],
                caption: str | None = None) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in r) + "</tr>" for r in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _inline_code(text: str) -> str:
    """``text`` escaped for HTML, its Markdown `code` spans as <code>."""
    import re

    parts = re.split(r"`([^`]+)`", text)
    return "".join(f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p)
                   for i, p in enumerate(parts))


_CSS = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; font-size: 12px; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 3px 6px; text-align: right; }
td:first-child { text-align: left; }
th { background: #eee; }
caption { font-size: 12px; text-align: left; padding: 2px 0; }
.held { color: #070; font-weight: bold; } .failed { color: #b00; font-weight: bold; }
figure { display: block; margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ccc; }
figcaption { font-size: 12px; }
pre { background: #f6f6f6; padding: 0.5em; overflow-x: auto; }
"""


def write_report_html(path: str | Path, table: Mapping, claims: Sequence[Mapping],
                      figures: Sequence[tuple[str, str]], extra_tables: Mapping | None = None,
                      notes: Sequence[str] = (), missing: Sequence[Mapping] = (),
                      undecided: Sequence[Mapping] = (),
                      comparison: Mapping | None = None, warning: str | None = None) -> Path:
    """Write ``report.html``: Table I, the claims, extra tables and the figures.

    ``figures`` are (relative image path, caption) pairs, relative to the report's folder, so
    the page opens from disk with no server. A partial run names its ``missing`` parts
    ({"what", "reason"}) at the top and its ``undecided`` claims in the claims list. A
    ``comparison`` ({"label", "folder", "table", "claims"}: the same reproduction under other
    settings) adds its claims beside these and its Table I. A ``warning`` (the run's setup
    lies outside where the claims were found stable) comes first.
    """
    meta = table["meta"]
    header, rows = table1_rows(table)
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>activestereo: reproduction of Lim 2009, Table I</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Optimized projection patterns (Lim, ICRA 2009), reproduced in simulation</h1>",
        f"<p>Scenes <code>{html.escape(meta['scene'])}</code> (static) and "
        f"<code>{html.escape(meta['dynamic_scene'])}</code> (dynamic), {meta['resolution']}, "
        f"engine {html.escape(meta['engine'])}, mask {html.escape(meta['mask'])}, "
        f"{html.escape(meta['aggregation'])}.</p>",
    ]
    if warning:
        parts.append(f"<p class='failed'><b>Warning:</b> {html.escape(warning)}</p>")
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
        parts.append(_html_table(["claim", "this run", comparison["label"], "verdict"],
                                 [[*r[:3], r[3] or "same"] for r in
                                  comparison_rows(claims, comparison["claims"])]))
        parts.append(f"<p>Table I with {label}:</p>")
        parts.append(_html_table(*table1_rows(comparison["table"])))
        parts.append(_html_table(*correct_rows(comparison["table"]),
                                 caption=f"Correct (%) with {label}: evaluated pixels within 1 "
                                         "px of the GT, holes count as wrong"))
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
        parts += [f"<li>{_inline_code(n)}</li>" for n in notes]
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
                 f"Signed error, static {pattern_label(p)}, w_t = {SHORT_WT}")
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
                              comparison: Mapping | None = None,
                              setup: Mapping | None = None) -> dict:
    """Decide the claims, draw the summary figures and write the reproduction's report.

    ``table`` is Table I as :func:`experiments.paper.reproduce.reproduce` builds it (a partial run
    lacks some patterns), ``fig1`` / ``offbaseline`` / ``cloud`` the other stages' results
    (None if missing), ``disparity_range`` (px) the colour scale of Fig. 9, ``timings`` the
    stage times of this run (s, 0 for a reused stage), ``computed_s`` the time each finished
    stage took when it was computed (s; shown for the reused ones), ``started_s`` the run's
    ``time.perf_counter()`` start, ``missing`` the parts a partial run lacks ({"what",
    "reason"} dicts), ``comparison`` the same reproduction under other settings
    ({"label", "folder", "table", "claims"}: sharp optics), whose claims and Table I the
    report, claims.md and table1.md show beside these; ``setup`` ({"stripe_px",
    "stripe_camera_px", "warning"}) the run's stripe width, named in the notes, and its warning
    (:func:`experiments.paper.claims.setup_warning`) atop claims.md and the report. A figure
    that cannot be drawn is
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
            reraise_interrupt(exc)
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
    warning = (setup or {}).get("warning")
    if warning:
        document["setup_warning"] = warning
        claims_md = f"> **Warning**: {warning}\n\n" + claims_md
    write_json(out / "table1.json", document)
    atomic_write_text(out / "table1.md", table_md)
    atomic_write_text(out / "claims.md", claims_md)

    elapsed = time.perf_counter() - started_s
    stripes = ([f"Stripes {setup['stripe_px']} projector px = {setup['stripe_camera_px']:.3g} "
                "camera px wide."] if setup else [])
    notes = [*stripes, stage_times_note(timings, computed_s),
             f"Total {elapsed:.1f} s. Mitsuba variant {table['meta']['mitsuba_variant']}.",
             "Every number recomputes with `activestereo eval DATASET MAP.pfm` from the "
             "files named in table1.json (dynamic: add --frame N)."]
    report = write_report_html(out / "report.html", table, claims,
                               _figure_list(out, table, fig1, cloud, drawn),
                               extra_tables=_extra_tables(fig1, offbaseline), notes=notes,
                               missing=missing, undecided=undecided, comparison=comparison,
                               warning=warning)
    return {"claims": claims, "undecided": undecided, "missing": missing, "elapsed_s": elapsed,
            "report": report}
