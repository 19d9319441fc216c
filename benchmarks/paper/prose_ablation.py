"""The ablation's part of the protocol section: what keeps the Garg baseline (plain
Algorithm 1) from the entry where nothing is crowded; every number from ``ablation.json``.
Curvature totals are rad."""

from __future__ import annotations

from typing import Any

from .aggregate import median
from .text import run_note, seed_text, spread, table

ABLATION_INTRO = (
    "*Ablation of the Garg baseline.* Why does plain Algorithm 1 reach so few dwell segments "
    "even at {channels} channel per group, where nothing is crowded? The Garg baseline "
    "({order} first, {seeds}) as in the protocol, with the scenario's total curvature bound "
    "lifted to {lifted:g} rad (never binding), and with ten times the iterations. A channel "
    "counts as reached where the dense verifier passes it against the limits it was planned "
    "with; *within the bound* counts the reached channels whose total curvature stays within "
    "the original scenario's bound; a channel's *net turn* is the angle between its first and"
    " last tangent, a lower bound on the total curvature of any path with those end "
    "tangents."
)


def by_scenario_variant(raw: dict[str, Any]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """The records by (scenario, variant), in the raw file's order of variants."""
    grouped: dict[tuple[str, str], list[dict[str, Any]]] = {
        (name, variant): [] for name in raw["scenarios"] for variant in raw["settings"]["variants"]
    }
    for record in sorted(raw["runs"], key=lambda r: r["seed"]):
        grouped[record["scenario"], record["variant"]].append(record)
    return grouped


def count_cell(records: list[dict[str, Any]], key: str) -> str:
    """``median (min-max)/segments`` of ``key`` over the seeds."""
    return f"{spread([r[key] for r in records], lambda v: f'{v:g}')}/{records[0]['segments']}"


def spent(records: list[dict[str, Any]], key: str = "total_curvature") -> list[float]:
    """The total curvature (rad; or another per-channel ``key``, such as ``net_turn``) of
    every reached channel over the seeds."""
    return [total for r in records for total in r[key]]


def rad_cell(values: list[float]) -> str:
    """``median (min-max)`` in rad, ``-`` without values."""
    return spread(values, lambda v: f"{v:.2f}") if values else "-"


def ablation_table(raw: dict[str, Any]) -> str:
    """One row per scenario and variant."""
    rows = []
    for (name, variant), records in by_scenario_variant(raw).items():
        rows.append(
            [
                f"`{name}`",
                variant,
                f"{records[0]['iterations']}",
                f"{records[0]['bound']:.2f}",
                count_cell(records, "reached"),
                count_cell(records, "within_bound"),
                rad_cell(spent(records)),
                rad_cell(spent(records, "net_turn")),
            ]
        )
    header = [
        "scenario",
        "variant",
        "iterations per channel",
        "total curvature bound rad",
        "dwell segments reached",
        "within the bound",
        "total curvature of the reached, rad",
        "net turn of the reached, rad",
    ]
    return table(header, rows)


def ablation_findings(raw: dict[str, Any]) -> str:
    """One sentence per scenario: reached as run, with the bound lifted and with ten times the
    iterations, and what the reached channels spend then."""
    grouped = by_scenario_variant(raw)
    as_run, lifted, longer = raw["settings"]["variants"]
    sentences = []
    for name in raw["scenarios"]:
        free = grouped[name, lifted]
        totals, bound = spent(free), free[0]["bound"]
        reached = {v: median([r["reached"] for r in grouped[name, v]]) for v in (as_run, longer)}
        spend = (
            f"its reached channels then spend a median of {median(totals):.2f} rad of "
            f"curvature, {median(totals) / bound:.1f}x the bound of {bound:.2f} rad, and "
            f"{sum(r['within_bound'] for r in free)} of {len(totals)} stay within it"
            if totals
            else "it still reaches none"
        )
        sentences.append(
            f"On `{name}` lifting the bound takes the Garg baseline from "
            f"{reached[as_run]:g} to {median([r['reached'] for r in free]):g} of "
            f"{free[0]['segments']} dwell segments (medians over the seeds); {spend}; ten times "
            f"the iterations reach {reached[longer]:g}."
        )
    return " ".join(sentences)


def ablation_block(raw: dict[str, Any]) -> list[str]:
    """The ablation's paragraphs and table."""
    settings = raw["settings"]
    intro = ABLATION_INTRO.format(
        channels=settings["channels"],
        order=settings["order"],
        seeds=seed_text(settings["seeds"]),
        lifted=settings["lifted_total_curvature"],
    )
    note = run_note(raw, seed_text(settings["seeds"]))
    return [intro, note, ablation_table(raw), ablation_findings(raw)]
