"""The protocol's report section: ribbons against both single-channel baselines, at each
method's feasible maximum (the paper's comparison) and at equal counts (the control), with
the dose view; every number from ``protocol.json``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from . import figures_protocol as figures
from . import protocol_view as view
from .aggregate import median
from .constants import EPS_HEADLINE, PAPER_COVERAGE
from .prose_ablation import ablation_block
from .text import figure_link, percent, run_note, seed_text, spread, table

PROTOCOL_INTRO = (
    "The paper's comparison (Sec. VII-B, Fig. 9) and a control, on `{scenarios}` with {low}-"
    "{high} channels per dwell group. *Ribbons*: the full pipeline (RRT + SQP). *Single, "
    "ribbonplan RRT* (`baseline --method ribbonplan`): our planner on one-channel "
    "ribbons at the channels' own dwell segments, {pitch_less}; the strongest single-channel "
    "baseline. *Single, Garg* (`baseline --method garg`): Garg et al. as the paper "
    "ran them: round channels of the full width (never below the printing lumen), a group's "
    "dwell segments spaced width + clearance + {margin:g} mm around the group's pose, torsion "
    "free, plain Algorithm 1 (one extension per sample, no connect, dynamic domain, restarts, "
    "bridges or twist steering), no optimizer. Both baselines plan the channels one after "
    "another, farthest from the entry first or nearest first, in one attempt. Every RRT has "
    "{iterations} iterations per ribbon or channel and no time limit, so the results do not "
    "depend on the machine or the workers; a plan counts only where the dense verifier "
    "passes it. A group that does not fit (a dwell segment outside the implant or overlapping "
    "another once spaced) is reported as such. Dose: `ribbonplan dose`'s defaults "
    "({prescription:g} Gy). {seeds}; cells are the median over the seeds."
)


def intro(raw: dict[str, Any]) -> str:
    """The section's first paragraph."""
    settings = raw["settings"]
    return PROTOCOL_INTRO.format(
        scenarios="`, `".join(raw["scenarios"]),
        low=min(settings["channels"]),
        high=max(settings["channels"]),
        pitch_less=f"the pitch less the clearance and {settings['margin']:g} mm wide",
        margin=settings["margin"],
        iterations=settings["max_iterations"],
        prescription=settings["dose"]["prescription"],
        seeds=seed_text(settings["seeds"]).capitalize(),
    )


def reached_cell(records: list[dict[str, Any]]) -> str:
    """``reached/segments`` (medians), or that the group does not fit."""
    if not any(r["fits"] for r in records):
        return "does not fit"
    fitting = [r for r in records if r["fits"]]
    segments = fitting[0]["segments"]
    return f"{segments - view.unreached(fitting):g}/{segments}"


def reached_table(grouped: dict[view.Case, view.Records], counts: list[int]) -> str:
    """Dwell segments reached per case and count, and the largest count planned completely."""
    rows = [
        [
            view.case_label(case),
            *(reached_cell(records[c]) for c in counts),
            spread(view.feasible_maxima(records), lambda v: f"{v:g}"),
        ]
        for case, records in grouped.items()
    ]
    header = ["case", *(f"{c} per group" for c in counts), "largest count planned completely"]
    return table(header, rows)


def measures(records: list[dict[str, Any]]) -> list[str]:
    """Coverage at the headline radius, eps_100, V100 and D90 (medians) of records."""
    if not records:
        return ["-"] * 4
    return [
        percent(view.medians(records, view.coverage_at)),
        f"{view.medians(records, view.eps_100):.1f}",
        number_or_dash(view.medians(records, view.dose_value("V100")), percent),
        number_or_dash(view.medians(records, view.dose_value("D90")), lambda v: f"{v:.2f}"),
    ]


def number_or_dash(value: float, text) -> str:
    """``text(value)``, ``-`` for NaN."""
    return "-" if math.isnan(value) else text(value)


def maximum_table(grouped: dict[view.Case, view.Records]) -> str:
    """Each case at its feasible maximum (per seed): the paper's comparison."""
    rows = []
    for case, records in grouped.items():
        at = view.at_maximum(records)
        count = spread(view.feasible_maxima(records), lambda v: f"{v:g}")
        rows.append([view.case_label(case), count, *measures(at)])
    header = [
        "case",
        "channels per group",
        f"coverage at {EPS_HEADLINE:g} mm",
        "eps_100 mm",
        "V100",
        "D90 Gy",
    ]
    return table(header, rows)


def equal_table(grouped: dict[view.Case, view.Records], counts: list[int]) -> str:
    """The control: coverage at the headline radius / V100 per case at every count."""
    rows = []
    for c in counts:
        cells = []
        for records in grouped.values():
            fitting = [r for r in records[c] if r["fits"]]
            if not fitting:
                cells.append("does not fit")
                continue
            v100 = view.medians(fitting, view.dose_value("V100"))
            cells.append(
                f"{percent(view.medians(fitting, view.coverage_at))} / "
                f"{number_or_dash(v100, percent)}"
            )
        rows.append([f"{c} per group", *cells])
    return table(["channels", *(view.case_label(case) for case in grouped)], rows)


def scenario_block(raw: dict[str, Any], name: str) -> list[str]:
    """The three tables of one scenario."""
    grouped = view.by_case(raw, name)
    counts = sorted(raw["settings"]["channels"])
    return [
        f"### `{name}`",
        "Dwell segments reached (of all the groups' channels):\n\n"
        + reached_table(grouped, counts),
        f"At each method's feasible maximum (the paper's comparison; the paper: ribbons "
        f"{percent(PAPER_COVERAGE['ribbons'])}, single channels "
        f"{percent(PAPER_COVERAGE['single'])} at {EPS_HEADLINE:g} mm):\n\n"
        f"{maximum_table(grouped)}",
        f"At equal counts (the control), coverage at {EPS_HEADLINE:g} mm / V100:\n\n"
        f"{equal_table(grouped, counts)}",
    ]


def section_protocol(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """The protocol section, ``None`` without its raw results."""
    raw = results.get("protocol")
    if raw is None:
        return None
    folder = out / "figures"
    parts = [
        "## The paper's protocol: ribbons against single channels, where space is tight",
        intro(raw),
        run_note(raw, seed_text(raw["settings"]["seeds"])),
    ]
    for name in raw["scenarios"]:
        parts += scenario_block(raw, name)
    counts = figures.counts_plot(raw, folder)
    parts.append(figure_link(out, counts, "Dwell segments reached, coverage and V100 by count"))
    parts += [figure_link(out, path, "Fig. 9 redrawn") for path in figures.fig9(raw, folder)]
    ablation = results.get("ablation")
    if ablation is not None:
        parts += ablation_block(ablation)
    parts.append(discussion(raw, ablation is not None))
    return "\n\n".join(parts)


def best_single(grouped: dict[view.Case, view.Records], method: str) -> view.Case:
    """The order of ``method`` with the larger median feasible maximum (then more dwell
    segments reached at the largest count that fits)."""

    def score(case: view.Case) -> tuple[float, float]:
        records = grouped[case]
        top = view.largest_fitting(records)
        reached = -view.unreached(records[top]) if top else -math.inf
        return median(view.feasible_maxima(records)), reached

    return max((case for case in grouped if case[0] == method), key=score)


def summary(grouped: dict[view.Case, view.Records], case: view.Case) -> dict[str, Any]:
    """A case's feasible maximum and its measures there, and its dwell segments reached at
    the largest count that fits it."""
    records = grouped[case]
    at = view.at_maximum(records)
    top = view.largest_fitting(records)
    entries = [r for r in records.get(top, []) if r["fits"]]
    return {
        "label": view.case_label(case),
        "maxima": view.feasible_maxima(records),
        "coverage": view.medians(at, view.coverage_at),
        "v100": view.medians(at, view.dose_value("V100")),
        "top": top,
        "unreached": view.unreached(entries),
        "segments": entries[0]["segments"] if entries else 0,
    }


def measured_text(item: dict[str, Any]) -> str:
    """``N per group completely (coverage C at 21 mm, V100 V)`` (N the median over the seeds
    and its range, as in the tables), or that it plans no count completely."""
    if not any(item["maxima"]):
        return "no count completely"
    v100 = number_or_dash(item["v100"], percent)
    count = spread(item["maxima"], lambda v: f"{v:g}")
    return (
        f"{count} per group completely (coverage {percent(item['coverage'])} at "
        f"{EPS_HEADLINE:g} mm, V100 {v100})"
    )


def scenario_findings(raw: dict[str, Any], name: str) -> str:
    """One paragraph of measured findings on a scenario."""
    grouped = view.by_case(raw, name)
    ribbons = summary(grouped, view.CASES[0])
    single = summary(grouped, best_single(grouped, "ribbonplan"))
    garg = summary(grouped, best_single(grouped, "garg"))
    return (
        f"On `{name}` the ribbons plan {measured_text(ribbons)}; the better order of the "
        f"single channels with ribbonplan's RRT ({single['label']}) plans "
        f"{measured_text(single)} and leaves {single['unreached']:g} of {single['segments']} "
        f"dwell segments unreached at {single['top']} per group; Garg's baseline "
        f"({garg['label']}), whose wider spacing fits at most {garg['top']} per group, plans "
        f"{measured_text(garg)} and leaves {garg['unreached']:g} of {garg['segments']} "
        f"unreached at {garg['top']} per group. {saturation(grouped)}"
    )


def saturation(grouped: dict[view.Case, view.Records]) -> str:
    """The least count at which the ribbons' coverage at the headline radius is complete."""
    ribbons = grouped[view.CASES[0]]
    full = [
        c
        for c, entries in sorted(ribbons.items())
        if entries[0]["fits"] and view.medians(entries, view.coverage_at) >= 1.0
    ]
    if not full:
        return f"The ribbons never cover every tumour point at {EPS_HEADLINE:g} mm."
    return (
        f"The ribbons cover every tumour point at {EPS_HEADLINE:g} mm from {full[0]} per group on."
    )


def discussion(raw: dict[str, Any], ablated: bool) -> str:
    """The measured findings per scenario, then what they mean (``ablated``: with the
    ablation's results)."""
    findings = " ".join(scenario_findings(raw, name) for name in raw["scenarios"])
    garg = GARG_ABLATED if ablated else GARG_NOT_ABLATED
    seeds = len(raw["settings"]["seeds"])
    full = "" if seeds >= FULL_SEEDS else FULL_RUN
    return f"**Discussion.** {findings}\n\n{MEANING.format(garg=garg, full=full)}"


#: What the findings mean (the numbers are in the paragraph and tables above).
MEANING = (
    "*Where ribbons win, and why.* Only where space is tight, and only in how many channels"
    " can be planned: on `implant-crowded`, where every group bends and the side groups "
    "pass over each other, the ribbons plan every channel up to the largest count that fits"
    " while the strongest single-channel planner, in either order, leaves dwell segments "
    "unreached at the larger counts (the findings above). A ribbon is one search (and one "
    "optimization) per group: its channels move together, so a group needs one corridor; "
    "single channels planned one after another each need their own path around those "
    "planned before them, and the last ones are blocked where the groups' paths cross, "
    "whichever order is used. On `implant-fig8`, whose groups point almost straight at the "
    "base, there is no crowding and no difference at all: the single channels reach every "
    "dwell segment and their coverage and dose equal the ribbons' by construction (the same"
    " dwell points).\n\n"
    "*Where they do not.* In the clinical measures the difference is small or nil: coverage"
    " at 21 mm saturates at a few channels per group, so the channels the single channels "
    "miss at the larger counts change neither the coverage at 21 mm nor, once the "
    "dwell-time LP re-weights the dwells that remain, V100 and D90 by more than a fraction "
    "of a point (tables above). The paper's headline gap (100% against 54% at 21 mm) does "
    "not appear between ribbons and a strong single-channel planner. It does appear against"
    " the Garg baseline, but for a reason that is not the paper's: plain Algorithm 1 "
    "reaches only a few dwell segments even at one channel per group, where nothing is "
    "crowded. {garg} Its wider spacing also makes the larger groups not fit. That gap "
    "measures plain Algorithm 1 under these bounds, not the benefit of ribbons.\n\n"
    "*Limits of this run.* One iteration budget per ribbon or channel for every method "
    "(plain Algorithm 1 adds one step per iteration, ribbonplan's RRT up to a hundred), the"
    " seeds stated above{full}, and scenarios re-created from the paper's text."
)
#: The Garg baseline's failure where nothing is crowded, explained by the ablation.
GARG_ABLATED = (
    "Its uniformly sampled controls turn back and forth, and every turn counts towards the "
    "scenario's total curvature bound. The ablation above measures how much that bound and "
    "the iteration budget each hold it back: how many more dwell segments it reaches with "
    "the bound lifted, how far beyond the bound its channels then go, and what ten times the "
    "iterations reach within it."
)
#: The same, without the ablation's results to show it.
GARG_NOT_ABLATED = (
    "Why is not measured in these results; run the ablation (`python -m benchmarks.paper "
    "--experiments ablation`) to see whether the total curvature bound or the iterations hold"
    " it back."
)
#: Seeds of the full protocol, and what the discussion says when fewer were run.
FULL_SEEDS = 10
FULL_RUN = (
    " (the full protocol is `python -m benchmarks.paper --experiments protocol ablation "
    "--seeds 10 --workers N`)"
)
