"""The claims analysis (experiments/sweeps/claims.yaml, optics.yaml): each claim of the paper
decided per group of points (stripe width and scale, or the lenses) with the functions and
thresholds of experiments.paper.claims, as a Markdown table and a map per claim."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.harness.lineplot import _hashable, _label, _ok_rows
from experiments.paper import claims as paper_claims
from experiments.paper.analyses.common import _analysis_inputs
from experiments.paper.figures import pattern_label
from sim.io import atomic_write_text

__all__ = ["claims_by_group", "claims_markdown", "draw_claims", "write_claims_analysis"]

#: parameters that make up one Table I inside a group (the rest name the group)
TABLE_PARAMETERS = ("pattern", "wt", "scene", "frames", "score_from")


CLAIM_NAMES = paper_claims.STATIC_CLAIMS + paper_claims.DYNAMIC_CLAIMS


def _group_parameters(rows: Sequence[Mapping]) -> list[str]:
    names = list(rows[0]["params"]) if rows else []
    return [n for n in names if n not in TABLE_PARAMETERS
            and len({_hashable(r["params"][n]) for r in rows}) > 1]


def claims_by_group(rows: Sequence[Mapping]) -> dict:
    """The paper's claims decided (by :func:`experiments.paper.report.static_claims` and
    ``dynamic_claims``, with their thresholds) for each group of rows that share every
    parameter but those of :data:`TABLE_PARAMETERS`. Static rows are those without a
    ``moving`` region. Returns {"parameters": [group parameter names], "groups": [{"group":
    {name: value}, "claims": {name: claim dict or {"undecided": why}}}], "failed": count}."""
    ok, failed = _ok_rows(rows)
    names = _group_parameters(ok)
    groups: dict[tuple, dict] = {}
    for r in ok:
        g = groups.setdefault(tuple(_hashable(r["params"][n]) for n in names),
                              {"static": {}, "dynamic": {}})
        p, m = r["params"], r["metrics"]
        if "moving" in m:
            g["dynamic"].setdefault(p["pattern"], {})[str(p["wt"])] = {
                **m["nonocc"], "moving_region": m["moving"]}
        else:
            g["static"].setdefault(p["pattern"], {})[str(p["wt"])] = m["nonocc"]
    out = []
    for values, tables in groups.items():
        claims = {}
        for section, decide, claim_names in (
                ("static", paper_claims.static_claims, paper_claims.STATIC_CLAIMS),
                ("dynamic", paper_claims.dynamic_claims, paper_claims.DYNAMIC_CLAIMS)):
            try:
                decided = decide(tables[section])
            except (KeyError, ValueError, TypeError) as exc:
                why = (f"needs {section} rows of {exc}" if isinstance(exc, KeyError)
                       else str(exc))
                for c in claim_names:
                    claims[c] = {"undecided": why}
                continue
            claims.update({c["name"]: c for c in decided})
        out.append({"group": dict(zip(names, values, strict=True)), "claims": claims})
    return {"parameters": names, "groups": out, "failed": failed}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * float(v):.1f}"


def claim_summary(name: str, claim: Mapping) -> tuple[str, float | None]:
    """(a short text of the numbers behind ``claim``, the number its figure shows: % points
    or %)."""
    n = claim.get("numbers", {})
    if name == "snb_beats_rand_wt3":
        return (f"SNB {_pct(n['snb_correct'])} vs RAND {_pct(n['rand_correct'])} %, RMS "
                f"{n['snb_rms']:.2f} vs {n['rand_rms']:.2f}",
                100 * (n["snb_correct"] - n["rand_correct"]))
    if name == "gray_fails_wt3":
        return f"GRAY {_pct(n['gray_correct'])} %", 100 * n["gray_correct"]
    if name == "gray_clean_wt6":
        return (f"GRAY {_pct(n['gray_correct_wt6'])} vs SNB(3) {_pct(n['snb_correct_wt3'])} %",
                100 * n["gray_correct_wt6"])
    if name == "dynamic_error_grows_with_wt":
        wrong = sorted((int(k.rsplit("wt", 1)[1]), v) for k, v in n.items())
        text = ("wrong " + " / ".join(f"{_pct(v)}" for _, v in wrong) + " % (w_t "
                + ", ".join(str(w) for w, _ in wrong) + ")")
        return text, 100 * (wrong[-1][1] - n[f"snb_wrong_or_missing_wt{paper_claims.SHORT_WT}"])
    if name == "snb_wins_dynamic":
        best = {k.split("_")[0]: v for k, v in n.items()}
        others = max((v for k, v in best.items() if k != "snb"), default=None)
        text = ", ".join(f"{pattern_label(k)} {_pct(v)}"
                         for k, v in best.items())
        return text + " %", (None if others is None else 100 * (best["snb"] - others))
    return ", ".join(f"{k} {v}" for k, v in n.items()), None


def _statement(name: str) -> str:
    return {"snb_beats_rand_wt3": "static, w_t = 3: SNB beats RAND (RMS and correct)",
            "gray_fails_wt3": f"static, w_t = 3: GRAY fails (< {paper_claims.FAIL_CORRECT:.0%} "
                              "correct)",
            "gray_clean_wt6": f"static, w_t = 6: GRAY clean (>= {paper_claims.CLEAN_RELATIVE:.0%} "
                              "of SNB at w_t = 3)",
            "dynamic_error_grows_with_wt": "moving region: SNB's errors grow with w_t",
            "snb_wins_dynamic": "moving region: SNB's best w_t beats every w_t of RAND and "
                                "GRAY"}.get(name, name)


def claims_markdown(analysis: Mapping, title: str = "claims") -> str:
    """The claims of every group as a Markdown table (one row per group, one column per
    claim: held / no, with the numbers)."""
    names = analysis["parameters"]
    lines = [f"# {title}: where the paper's claims hold", "",
             "Each claim decided by `experiments/paper/claims.py` (the thresholds of `reproduce`) "
             "from the rows of one group. Correct = evaluated pixels within 1 px (holes "
             "wrong), %.", ""]
    for c in CLAIM_NAMES:
        lines.append(f"- **{c}**: {_statement(c)}")
    header = [*names, *CLAIM_NAMES]
    lines += ["", "| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for g in analysis["groups"]:
        cells = [_label(_hashable(v)) for v in g["group"].values()]
        for c in CLAIM_NAMES:
            claim = g["claims"].get(c, {"undecided": "no rows"})
            if "undecided" in claim:
                cells.append(f"undecided: {claim['undecided']}")
            else:
                text, _ = claim_summary(c, claim)
                cells.append(("held" if claim["held"] else "**no**") + f": {text}")
        lines.append("| " + " | ".join(cells) + " |")
    held = {c: sum(bool(g["claims"].get(c, {}).get("held")) for g in analysis["groups"])
            for c in CLAIM_NAMES}
    lines += ["", "Held in " + ", ".join(f"{c} {held[c]}/{len(analysis['groups'])}"
                                          for c in CLAIM_NAMES) + " groups."]
    if analysis["failed"]:
        lines.append(f"{analysis['failed']} failed points were left out.")
    return "\n".join(lines) + "\n"


def draw_claims(analysis: Mapping, path: str | Path, title: str = "claims") -> Path:
    """One panel per claim: a map over the group parameters (the first two: x and y), green
    where it holds, red where not, grey undecided, each cell labelled with its number."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from experiments.evaluation.visualize import write_figure

    names = analysis["parameters"]
    groups = analysis["groups"]
    if len(names) >= 2:
        xname, yname = ("stripe_px", next(n for n in names if n != "stripe_px")) \
            if "stripe_px" in names else (names[0], names[1])
        rest = [n for n in names if n not in (xname, yname)]
    else:
        xname, yname, rest = (names[0] if names else None), None, []

    def xlabel(g):
        v = [_label(_hashable(g["group"][xname]))] if xname else ["all"]
        return ", ".join(v + [f"{n}={_label(_hashable(g['group'][n]))}" for n in rest])

    xs = list(dict.fromkeys(xlabel(g) for g in groups))
    ys = list(dict.fromkeys(_label(_hashable(g["group"][yname])) if yname else ""
                            for g in groups))
    if xname and not rest and all(isinstance(g["group"][xname], (int, float)) for g in groups):
        xs.sort(key=float)
    if yname and all(isinstance(g["group"][yname], (int, float)) for g in groups):
        ys.sort(key=float)
    fig, axes = plt.subplots(1, len(CLAIM_NAMES), squeeze=False, constrained_layout=True,
                             figsize=(max(3.0, 0.55 * len(xs) + 1.2) * len(CLAIM_NAMES),
                                      0.5 * len(ys) + 2.4))
    cmap = ListedColormap(["#d9d9d9", "#e06666", "#93c47d"])
    for ax, c in zip(axes[0], CLAIM_NAMES, strict=True):
        grid = [[0] * len(xs) for _ in ys]
        for g in groups:
            i = ys.index(_label(_hashable(g["group"][yname])) if yname else "")
            j = xs.index(xlabel(g))
            claim = g["claims"].get(c, {"undecided": ""})
            grid[i][j] = 0 if "undecided" in claim else (2 if claim["held"] else 1)
            number = None if "undecided" in claim else claim_summary(c, claim)[1]
            if number is not None:
                ax.text(j, i, f"{number:.1f}", ha="center", va="center", fontsize=7)
        ax.imshow(grid, cmap=cmap, vmin=0, vmax=2, aspect="auto", origin="lower")
        ax.set_xticks(range(len(xs)), xs, rotation=90 if rest else 0, fontsize=8)
        ax.set_yticks(range(len(ys)), ys, fontsize=8)
        ax.set_xlabel(xname or "")
        ax.set_ylabel(yname or "")
        ax.set_title(_statement(c), fontsize=8, wrap=True)
    fig.suptitle(f"{title}: green = the claim holds, red = not, grey = undecided. Numbers: "
                 "SNB - RAND correct (points); GRAY correct (%); SNB's wrong share at the "
                 "largest w_t - at w_t = 3 (points); SNB's best - the others' best (points)",
                 fontsize=9)
    return write_figure(fig, path, dpi=90)


def write_claims_analysis(folder: str | Path, out: str | Path | None = None) -> dict:
    """Read a claims sweep's rows from ``folder``, write ``<name>.md`` and ``<name>.png`` into
    ``out`` (default ``folder/analysis``; name: the sweep's, so claims.yaml writes claims.md
    and optics.yaml optics.md); returns {"markdown", "figure", "analysis"}."""
    name, analysis, out = _analysis_inputs(
        folder, out, claims_by_group, lambda a: not a["groups"],
        "no finished point to analyse; run the sweep first")
    stem = name if name and name.replace("-", "").replace("_", "").isalnum() else "claims"
    md = atomic_write_text(out / f"{stem}.md", claims_markdown(analysis, name))
    fig = draw_claims(analysis, out / f"{stem}.png", name)
    return {"markdown": md, "figure": fig, "analysis": analysis}
