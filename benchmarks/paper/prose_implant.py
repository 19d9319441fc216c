"""The report's sections on implant-fig8: Fig. 8 and Table I, and Sec. VII-B with Fig. 9
(coverage of ribbons and single channels), from the raw results."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmarks.paper_table import PAPER_OPT, PAPER_RRT

from . import figures
from .aggregate import (
    fraction,
    maximum,
    mean,
    median,
    num,
    ribbons_by_channels,
    ribbons_label,
    runs_of,
    same_coverage,
    single_by_case,
    single_label,
    table1_times,
)
from .constants import BASELINE_CHANNELS, EPS_HEADLINE, ORDERS, PAPER_COVERAGE
from .text import (
    count,
    figure_link,
    percent,
    range_text,
    run_note,
    same_run,
    seconds,
    seed_text,
    spread,
    words,
)
from .text import table as markdown_table

TABLE1_INTRO = (
    "For every channel count the RRT runs with each of {seeds} seeds (default settings, "
    "time limit {limit:g} s per ribbon, up to {attempts} prioritised attempts) and the optimizer "
    "(simultaneous) from every solved RRT plan. *RRT time* is the mean over all seeds (the "
    "paper's is the mean of ten runs), *optimizer time* the mean over the optimized seeds, "
    "its own final verification included; *total* is their sum, as in the paper. *Success*: "
    "RRT: every ribbon solved and the plan verified; optimizer: its own ribbons returned (no "
    "fallback) and verified. Objectives are means over the optimized seeds (rad²). The paper's "
    "Table I gives times only."
)
TABLE1_HEADER = (
    "channels",
    "RRT success",
    "RRT mean s (median, max)",
    "paper RRT s",
    "optimizer success",
    "optimizer mean s (max)",
    "paper optimizer s",
    "total s",
    "paper total s",
    "objective RRT -> optimized",
    "optimizer iterations",
)


def section_table1(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """Fig. 8 and Table I: 1..6 channels per ribbon on implant-fig8."""
    raw = results.get("table1")
    if raw is None:
        return None
    options = raw["settings"]
    folder = out / "figures"
    parts = [
        f"## Fig. 8 and Table I: channels per ribbon on `{raw['scenario']}`",
        TABLE1_INTRO.format(
            seeds=len(options["seeds"]),
            limit=options["time_limit"],
            attempts=options["rrt_attempts"],
        ),
        markdown_table(TABLE1_HEADER, [table1_row(entry) for entry in raw["counts"]]),
        run_note(raw, seed_text(options["seeds"])),
        figure_link(out, figures.table1_plot(raw, folder), "Table I: times, ours and the paper's"),
    ]
    path = figures.fig8(raw, folder)
    if path is not None:
        parts.append(figure_link(out, path, "Fig. 8: RRT and optimized ribbons in the implant"))
    parts.append(table1_discussion(raw))
    return "\n\n".join(parts)


def table1_row(entry: dict[str, Any]) -> list[str]:
    """One channel count's row of Table I."""
    channels, runs = entry["channels"], runs_of(entry["runs"])
    rrt_times = [r.rrt_time for r in runs]
    optimized = [r for r in runs if r.opt_ok()]
    opt_times = [r.opt().time for r in optimized]
    before = mean([r.rrt_totals.objective for r in optimized])
    after = mean([r.opt().objective for r in optimized])
    iterations = median([r.opt().iterations for r in optimized])
    tried = [r for r in runs if r.modes]
    return [
        str(channels),
        count([r.rrt_ok for r in runs]),
        f"{seconds(mean(rrt_times))} ({seconds(median(rrt_times))}, {seconds(max(rrt_times))})",
        f"{PAPER_RRT[channels]:.1f}",
        count([r.opt_ok() for r in tried]),
        f"{seconds(mean(opt_times))} ({seconds(maximum(opt_times))})",
        f"{PAPER_OPT[channels]:.1f}",
        seconds(mean(rrt_times) + mean(opt_times)),
        f"{PAPER_RRT[channels] + PAPER_OPT[channels]:.1f}",
        f"{before:.3f} -> {after:.4f}",
        f"{iterations:.0f}" if iterations == iterations else "-",
    ]


def too_many_channels(raw: dict[str, Any]) -> str:
    """What happened with one channel more than Table I's largest count."""
    found = raw["too_many_channels"]
    channels, error = found["channels"], found["error"]
    if error is not None:
        return (
            f"with {channels} channels per ribbon our scenario is invalid before planning "
            f"(`{raw['scenario']}`, {error})"
        )
    return f"with {channels} channels per ribbon our scenario is valid (not planned here)"


def table1_discussion(raw: dict[str, Any]) -> str:
    """The Table I comparison with the paper, from the numbers."""
    channels, rrt, opt = table1_times(raw)
    rrt_ratio = [PAPER_RRT[c] / t for c, t in zip(channels, rrt, strict=True)]
    opt_ratio = [PAPER_OPT[c] / t for c, t in zip(channels, opt, strict=True)]
    runs = [run for entry in raw["counts"] for run in runs_of(entry["runs"])]
    ok = sum(r.opt_ok() for r in runs)
    its = median([r.opt().iterations for r in runs if r.opt_ok()])
    low, high = channels[0], channels[-1]
    return (
        f"**Against the paper.** The paper's RRT time grows from {PAPER_RRT[low]} s ({low} "
        f"channel{'s' if low > 1 else ''}) to {PAPER_RRT[high]} s ({high} channels) and its "
        f"optimizer time from {PAPER_OPT[low]} s to {PAPER_OPT[high]} s. Our mean RRT times are "
        f"{seconds(rrt[0])} s and {seconds(rrt[-1])} s "
        f"({range_text(rrt, 2)} s over the {words(len(channels))} counts; the paper's are "
        f"{range_text(rrt_ratio, 0)} times ours) and our optimizer times {seconds(opt[0])} s "
        f"and {seconds(opt[-1])} s ({range_text(opt, 2)} s; the paper's "
        f"{range_text(opt_ratio, 0)} times ours); the pipeline (RRT, optimizer, verifier) "
        f"succeeded on {ok} of {len(runs)} runs. The times are not comparable one to one: the "
        f"paper's is C++ with Bullet on a 3.5 GHz i7 core, ours is Python with coal and Clarabel "
        f"on the machine above (one pinned core); our RRT has features the paper does not "
        f"describe (connecting straight to free targets, restarts, prioritised re-planning) "
        f"and our optimizer restores the dynamics and the entry plane after every step (see "
        f"`ribbonplan/planning/sqp/run.py`; median {its:.0f} iterations per run here, the paper "
        f"gives no count); and our implant, tumours and dwell poses are re-created from the "
        f"paper's text (`ribbonplan/scenarios/{raw['scenario']}.yaml`), not its files. The "
        f"paper found no solution above {words(high)} channels; {too_many_channels(raw)}."
    )


COVERAGE_INTRO = (
    "Coverage (the contract's, after Garg et al.): the fraction of tumour grid points ({grid:g} "
    "mm grid) with a dwell point of a solved ribbon within eps; dwell points are the centres of "
    "the ~{source:g} mm cells of each channel's dwell segment; `eps_100` is the least eps "
    "covering every point. *Ribbons*: `{scenario}` through the full pipeline. *Single "
    "channels*: the baseline of `ribbonplan.evaluation.baseline`: every channel of every dwell "
    "group becomes its own one-channel ribbon at the same dwell segment (pitch reduced by the "
    "clearance plus {margin} mm), planned by the sequential RRT in one attempt (time limit "
    "{limit:g} s per channel), each solved channel an obstacle for the next, farthest from the "
    "entry first or nearest first. The paper's comparison uses {few} channels per group "
    "({few_total} channels, its Fig. 9a); we also run {many} per group ({many_total}, the full "
    "placement of its Fig. 8b). For the single channels, figures are median (min-max) over the "
    "seeds."
)


def section_coverage(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """Sec. VII-B: coverage of ribbons versus single channels in both orders."""
    cov, base = results.get("coverage"), results.get("baseline")
    if cov is None or base is None:
        return None
    folder = out / "figures"
    parts = [
        "## Sec. VII-B and Fig. 9: coverage, ribbons versus single channels",
        COVERAGE_INTRO.format(
            grid=cov["grid"],
            source=cov["source_length"],
            scenario=cov["scenario"],
            margin=base["settings"]["margin"],
            limit=base["settings"]["time_limit"],
            **channel_counts(base),
        ),
        coverage_table(cov, base),
        coverage_note(cov, base),
        figure_link(out, figures.coverage_plot(cov, base, folder), "Coverage curves"),
        figure_link(out, figures.fig9(cov, base, folder), "Fig. 9: single channels, both orders"),
        coverage_discussion(cov, base),
        *dose_view(cov, base),
    ]
    return "\n\n".join(parts)


def channel_counts(base: dict[str, Any]) -> dict[str, Any]:
    """The baseline's two channel counts per group, in words, and their channel totals."""
    groups = base["runs"][0]["groups"]
    few, many = BASELINE_CHANNELS
    return {
        "few": words(few),
        "few_total": few * groups,
        "many": words(many),
        "many_total": many * groups,
    }


def coverage_note(cov: dict[str, Any], base: dict[str, Any]) -> str:
    """The line under the coverage table: seeds and run (two lines if two runs)."""
    ribbons = f"ribbons: {seed_text(cov['settings']['seeds'])}"
    single = f"single channels: {seed_text(base['settings']['seeds'])}"
    if same_run(cov, base):
        return run_note(cov, f"{ribbons}; {single}")
    return run_note(cov, ribbons) + "\n\n" + run_note(base, single)


def ribbons_row(entry: dict[str, Any]) -> list[str]:
    """The coverage table's row of a ribbons plan."""
    measured = entry["coverage"]
    return [
        ribbons_label(entry),
        f"{entry['solved']}/{entry['ribbons']} ribbons",
        "yes" if entry["verified"] else "no",
        str(measured["dwell_points"]),
        percent(fraction(measured, EPS_HEADLINE)),
        f"{measured['eps_100']:.1f}",
        percent(PAPER_COVERAGE["ribbons"]) + " (Fig. 8b)",
    ]


def single_row(channels: int, entries: list[dict[str, Any]]) -> list[str]:
    """The coverage table's row of the single channels of one count and order, over seeds."""
    paper = percent(PAPER_COVERAGE["single"]) + " (Fig. 9a)" if channels == 3 else "-"
    measured = [e["coverage"] for e in entries]
    return [
        single_label(entries[0], seed=False),
        spread([e["solved"] for e in entries], lambda v: f"{v:g}") + f"/{entries[0]['ribbons']} "
        "channels",
        count([e["verified"] for e in entries]),
        spread([m["dwell_points"] for m in measured], lambda v: f"{v:g}"),
        spread([fraction(m, EPS_HEADLINE) for m in measured], percent),
        spread([m["eps_100"] for m in measured], lambda v: f"{v:.1f}"),
        paper,
    ]


def tumour_text(cov: dict[str, Any]) -> str:
    """The tumours, e.g. ``three spheres of radius 7 mm``."""
    shapes = cov["tumours"]
    kinds = {next(iter(shape)) for shape in shapes}
    radii = {shape["sphere"]["radius"] for shape in shapes} if kinds == {"sphere"} else set()
    if len(radii) == 1:
        return f"{words(len(shapes))} spheres of radius {radii.pop():g} mm"
    return f"{words(len(shapes))} tumours"


def coverage_table(cov: dict[str, Any], base: dict[str, Any]) -> str:
    """Rows: ribbons per channel count, single channels per count and order."""
    ribbons, single = ribbons_by_channels(cov), single_by_case(base)
    rows = []
    for channels in BASELINE_CHANNELS:
        rows.append(ribbons_row(ribbons[channels]))
        rows += [single_row(channels, single[(channels, order)]) for order in ORDERS]
    header = (
        "plan",
        "solved",
        "verified",
        "dwell points",
        f"coverage at {EPS_HEADLINE:g} mm",
        "eps_100 mm",
        "paper at 21 mm",
    )
    tumour = ribbons[BASELINE_CHANNELS[0]]["coverage"]["tumour_points"]
    return (
        markdown_table(header, rows)
        + f"\n\n{tumour} tumour points ({cov['grid']:g} mm grid, {tumour_text(cov)})."
    )


def coverage_discussion(cov: dict[str, Any], base: dict[str, Any]) -> str:
    """The Sec. VII-B comparison with the paper, from the numbers."""
    ribbons, single = ribbons_by_channels(cov), single_by_case(base)
    few, many = (ribbons[c] for c in BASELINE_CHANNELS)
    at = {c: fraction(ribbons[c]["coverage"], EPS_HEADLINE) for c in BASELINE_CHANNELS}
    lost = {case: [e["ribbons"] - e["solved"] for e in entries] for case, entries in single.items()}
    failures = "; ".join(
        f"{c} per group, {o} first: {spread(v, lambda x: f'{x:g}')}" for (c, o), v in lost.items()
    )
    every = all(e["solved"] == e["ribbons"] for entries in single.values() for e in entries)
    same = all(
        same_coverage(e["coverage"], ribbons[c]["coverage"])
        for (c, _), entries in single.items()
        for e in entries
    )
    counts = channel_counts(base)
    text = (
        f"**Against the paper.** The paper reports 100% coverage at 21 mm for its ribbons and "
        f"54% for the single channels of its Fig. 9a, whose planner could not fit more than "
        f"three channels per group and left dwell segments unreached. Our ribbons cover "
        f"{percent(at[many['channels']])} at 21 mm with {counts['many']} channels per ribbon "
        f"(full coverage from {many['coverage']['eps_100']:.1f} mm) and "
        f"{percent(at[few['channels']])} with {counts['few']} (from "
        f"{few['coverage']['eps_100']:.1f} mm). Single channels left unsolved (median, min-max "
        f"over the seeds): {failures}. "
    )
    text += coverage_verdict(every and same)
    if at[many["channels"]] < PAPER_COVERAGE["ribbons"] and many["solved"] == many["ribbons"]:
        text += (
            "Every ribbon was solved, so our ribbons' shortfall from the paper's 100% at "
            "21 mm comes from where the dwell segments are (coverage depends on nothing "
            "else), and ours (tumour centres and radii, dwell poses) are placed from the "
            "paper's description, not its files. "
        )
    return text + (
        "Our baseline is also not Garg et al.'s planner: it is our RRT with one-channel "
        "ribbons (narrower than a ribbon's pitch by the clearance plus the planning margin), "
        "planned in one attempt in the chosen order."
    )


def coverage_verdict(same: bool) -> str:
    """Whether the single channels reach the ribbons' coverage, in a sentence or two."""
    if same:
        return (
            "Every single-channel plan reached every dwell segment, in both orders and on "
            "every seed, so its coverage equals that of the ribbons with the same channel "
            "count (the curves coincide at every radius, and so does `eps_100`): in our "
            "re-created implant the single channels do not crowd each other out, and the "
            "paper's gap between ribbons and single channels does not appear. "
        )
    return (
        "Where single channels are unsolved their dwell points are lost, and their "
        "coverage is below the ribbons' with the same channel count. "
    )


DOSE_INTRO = (
    "**The dose view.** The same plans in the clinic's terms: the dwell times of every plan "
    "optimized by `ribbonplan dose` (TG-43, source `{source}`, S_K {air_kerma_strength:g} U, "
    "candidate dwells every {step:g} mm along each channel's dwell segment, the LP of "
    "`ribbonplan.dose.optimize`) for the same prescription, {prescription:g} Gy. V100 and V150 "
    "are the fractions of tumour points receiving at least 100 % and 150 % of it; D90 and D98 "
    "the dose that 90 % and 98 % of them receive at least. For the single channels, median "
    "(min-max) over the seeds."
)
DOSE_HEADER = ("plan", "V100", "V150", "D90 Gy", "D98 Gy", "total time s", "dwells with time")


def dose_cells(doses: list[dict[str, Any]]) -> list[str]:
    """The dose table's cells of one or more plans (the spread over them)."""

    def gray(value: float) -> str:
        return f"{value:.2f}"

    def column(key: str) -> list[float]:
        return [num(d[key]) for d in doses]

    return [
        spread(column("V100"), percent),
        spread(column("V150"), percent),
        spread(column("D90"), gray),
        spread(column("D98"), gray),
        spread(column("total_time"), lambda v: f"{v:.0f}"),
        spread([d["active_dwells"] for d in doses], lambda v: f"{v:g}")
        + f" of {doses[0]['dwells']}",
    ]


def dose_view(cov: dict[str, Any], base: dict[str, Any]) -> list[str]:
    """The dose table and its reading, when the raw results hold the doses."""
    ribbons, single = ribbons_by_channels(cov), single_by_case(base)
    entries = [*ribbons.values(), *(e for group in single.values() for e in group)]
    if not all("dose" in entry for entry in entries):
        return []
    rows = []
    for channels in BASELINE_CHANNELS:
        rows.append([ribbons_label(ribbons[channels]), *dose_cells([ribbons[channels]["dose"]])])
        for order in ORDERS:
            group = single[(channels, order)]
            rows.append(
                [single_label(group[0], seed=False), *dose_cells([e["dose"] for e in group])]
            )
    return [
        DOSE_INTRO.format(**cov["settings"]["dose"]),
        markdown_table(DOSE_HEADER, rows),
        dose_discussion(ribbons, single),
    ]


def dose_discussion(ribbons: dict[int, Any], single: dict[tuple[int, str], list]) -> str:
    """What the dose table says, from its numbers."""
    parts, equal = [], True
    for channels in BASELINE_CHANNELS:
        ours = ribbons[channels]["dose"]
        others = [e["dose"] for order in ORDERS for e in single[(channels, order)]]
        gap = max(abs(ours["V100"] - d["V100"]) for d in others)
        d90 = max(abs(ours["D90"] - d["D90"]) for d in others)
        equal = equal and gap < 1e-9 and d90 < 1e-9
        parts.append(
            f"with {words(channels)} channels per group the ribbons reach V100 "
            f"{percent(ours['V100'])} and D90 {ours['D90']:.2f} Gy, the single channels within "
            f"{gap * 100:.1f} percentage points of V100 and {d90:.2f} Gy of D90"
        )
    text = "At the same prescription, " + "; ".join(parts) + ". "
    plans = [*ribbons.values(), *(e for group in single.values() for e in group)]
    if not all(e["solved"] == e["ribbons"] for e in plans):
        return text + "Where channels are unsolved their dwell positions are lost to the LP."
    alike = "are the same, and so is the dose" if equal else "nearly coincide, and so does the dose"
    return text + (
        "Every channel of both methods was solved, and a channel's candidate dwell positions "
        f"lie on its dwell segment, which the scenario fixes: they {alike}. As for coverage, "
        "the dose tells ribbons and single channels apart only where the single channels leave "
        "dwell segments unreached."
    )
