"""The protocol's report section: ribbons against both single-channel baselines, at each
method's feasible maximum (the paper's comparison) and at equal counts (the control), with
the dose view; every number from ``protocol.json``, the words in ``templates/protocol.md``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from . import figures_protocol as figures
from . import protocol_view as view
from .aggregate import median
from .constants import EPS_HEADLINE, PAPER_COVERAGE
from .prose_ablation import ablation_block
from .text import figure_link, fill, percent, run_note, seed_text, spread, table


def intro(raw: dict[str, Any]) -> str:
    """The section's heading and first paragraph."""
    settings = raw["settings"]
    return fill(
        "protocol",
        "section",
        scenarios="`, `".join(raw["scenarios"]),
        low=min(settings["channels"]),
        high=max(settings["channels"]),
        margin=f"{settings['margin']:g}",
        iterations=settings["max_iterations"],
        prescription=f"{settings['dose']['prescription']:g}",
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


def scenario_block(raw: dict[str, Any], name: str) -> str:
    """The three tables of one scenario, with its heading."""
    grouped = view.by_case(raw, name)
    counts = sorted(raw["settings"]["channels"])
    return fill(
        "protocol",
        "scenario",
        scenario=name,
        reached=reached_table(grouped, counts),
        paper_ribbons=percent(PAPER_COVERAGE["ribbons"]),
        paper_single=percent(PAPER_COVERAGE["single"]),
        eps=f"{EPS_HEADLINE:g}",
        maximum=maximum_table(grouped),
        equal=equal_table(grouped, counts),
    )


def section_protocol(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """The protocol section, ``None`` without its raw results."""
    raw = results.get("protocol")
    if raw is None:
        return None
    folder = out / "figures"
    parts = [intro(raw), run_note(raw, seed_text(raw["settings"]["seeds"]))]
    parts += [scenario_block(raw, name) for name in raw["scenarios"]]
    counts = figures.counts_plot(raw, folder)
    parts.append(figure_link(out, counts, "protocol", "counts-figure"))
    parts += [
        figure_link(out, path, "protocol", "fig9-figure") for path in figures.fig9(raw, folder)
    ]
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
        return fill("protocol", "planned-none")
    return fill(
        "protocol",
        "planned-completely",
        count=spread(item["maxima"], lambda v: f"{v:g}"),
        coverage=percent(item["coverage"]),
        eps=f"{EPS_HEADLINE:g}",
        v100=number_or_dash(item["v100"], percent),
    )


def scenario_findings(raw: dict[str, Any], name: str) -> str:
    """One paragraph of measured findings on a scenario."""
    grouped = view.by_case(raw, name)
    ribbons = summary(grouped, view.CASES[0])
    single = summary(grouped, best_single(grouped, "ribbonplan"))
    garg = summary(grouped, best_single(grouped, "garg"))
    return fill(
        "protocol",
        "scenario-findings",
        scenario=name,
        ribbons=measured_text(ribbons),
        single_case=single["label"],
        single=measured_text(single),
        single_unreached=f"{single['unreached']:g}",
        single_segments=single["segments"],
        single_top=single["top"],
        garg_case=garg["label"],
        garg_top=garg["top"],
        garg=measured_text(garg),
        garg_unreached=f"{garg['unreached']:g}",
        garg_segments=garg["segments"],
        saturation=saturation(grouped),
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
        return fill("protocol", "never-saturated", eps=f"{EPS_HEADLINE:g}")
    return fill("protocol", "saturated", eps=f"{EPS_HEADLINE:g}", count=full[0])


def discussion(raw: dict[str, Any], ablated: bool) -> str:
    """The measured findings per scenario, then what they mean (``ablated``: with the
    ablation's results)."""
    findings = " ".join(scenario_findings(raw, name) for name in raw["scenarios"])
    seeds = len(raw["settings"]["seeds"])
    return fill(
        "protocol",
        "discussion",
        findings=findings,
        garg=fill("protocol", "garg-ablated" if ablated else "garg-not-ablated"),
        full="" if seeds >= FULL_SEEDS else " " + fill("protocol", "full-run"),
    )


#: Seeds of the full protocol: with fewer, the discussion names the full run.
FULL_SEEDS = 10
