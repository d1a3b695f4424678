"""The paper's claims, decided by the measured numbers: each claim a function of Table I's cells
(or of Fig. 1's and the off-baseline experiment's numbers) with its threshold, fixed before the
full-size run; the claims as Markdown, and what changes between two sets of claims."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from experiments.evaluation.metrics import correct_fraction
from experiments.paper.figures import FIG9_WT_VALUES, pattern_label
from experiments.paper.tables import format_number

__all__ = ["claims_markdown"]

# Thresholds of the claims, fixed before any run (docs/paper.md, "The claims, decided by the
# numbers"). "Correct" is the share of evaluated pixels with an estimate within 1 px, i.e.
# 1 - Middlebury's totbad at 1.0 px.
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


#: where the claims sweep (experiments/sweeps/claims.yaml, its results in
#: experiments/sweeps/results/claims.md) found every claim holding, on the default rig: scales
#: 0.25 .. 1, stripes of at least STABLE_STRIPE_CAMERA_PX camera px (3 projector px), and of
#: at least STABLE_STRIPE_CAMERA_PX_SMALL below scale 0.5 (at scale 0.25, 3-px stripes lost
#: snb_wins_dynamic)
STABLE_SCALES = (0.25, 1.0)
STABLE_STRIPE_CAMERA_PX = 1.875
STABLE_STRIPE_CAMERA_PX_SMALL = 2.5
#: the widest stripes the sweep tried: 8 projector px, 5 camera px on the default rig
STABLE_STRIPE_CAMERA_PX_MAX = 5.0


def setup_warning(scale: float, stripe_camera_px: float,
                  camera_px_per_projector_px: float = 0.625) -> str | None:
    """None when a run at ``scale`` with stripes ``stripe_camera_px`` camera px wide lies where
    the claims sweep found the claims stable, else the warning to print and report (naming
    the --stripe-px that would be, at ``camera_px_per_projector_px``)."""
    low, high = STABLE_SCALES
    if not low <= scale <= high:
        return (f"scale {scale:g} lies outside the scales the claims sweep tried ({low:g} to "
                f"{high:g}): the claims' verdicts are untested there "
                "(experiments/sweeps/results/claims.md)")
    least = STABLE_STRIPE_CAMERA_PX if scale >= 0.5 else STABLE_STRIPE_CAMERA_PX_SMALL
    if stripe_camera_px < least - 1e-9:
        return (f"stripes {stripe_camera_px:.3g} camera px wide are narrower than the "
                f"{least:g} px where the claims sweep found Table I's claims holding at scale "
                f"{scale:g}: verdicts here may flip because of the stripe width, not the "
                f"patterns (pass --stripe-px "
                f"{math.ceil(least / camera_px_per_projector_px - 1e-9)} or more; "
                "experiments/sweeps/results/claims.md)")
    most = STABLE_STRIPE_CAMERA_PX_MAX
    if stripe_camera_px > most + 1e-9:
        return (f"stripes {stripe_camera_px:.3g} camera px wide are wider than the {most:g} px "
                f"the claims sweep tried: the claims' verdicts are untested there (pass "
                f"--stripe-px {math.floor(most / camera_px_per_projector_px + 1e-9)} or less; "
                "experiments/sweeps/results/claims.md)")
    return None


def required_wt_values() -> dict[str, tuple[int, ...]]:
    """{what: the temporal windows (frames) it reads}: the claims and Fig. 9. A run must
    compute every one of them."""
    return {"the claims": tuple(CLAIM_WT_VALUES), "Fig. 9": tuple(FIG9_WT_VALUES)}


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
        absent = [pattern_label(p) for p in patterns if p not in table[section]]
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
