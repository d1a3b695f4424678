"""Table I in the paper's layout (RMS with coverage, the per-pixel standard deviation) and the
table of correct shares, as rows and as Markdown."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from experiments.evaluation.metrics import correct_fraction
from experiments.paper.figures import pattern_label

MISSING_CELL = "missing"  # a table cell whose stage did not finish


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
    names = [pattern_label(p) for p in patterns]
    header = (["w_t"] + [f"RMS static {n} (cov%)" for n in names]
              + [f"stddev static {n}" for n in names]
              + [f"RMS dynamic {n} (cov%)" for n in names])
    rows = []
    for wt in table["meta"]["wt"]:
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
    names = [pattern_label(p) for p in patterns]
    header = (["w_t"] + [f"static {n}" for n in names] + [f"dynamic {n}" for n in names]
              + [f"dynamic moving {n}" for n in names])
    def pct(cell):
        return MISSING_CELL if cell is None else format_percent(correct_fraction(cell))

    rows = []
    for wt in table["meta"]["wt"]:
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
        f"`{meta['scene']}` (static) and `{meta['dynamic_scene']}` (dynamic, stop "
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
