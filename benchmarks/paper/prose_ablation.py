"""The ablation's part of the protocol section: what keeps the Garg baseline (plain
Algorithm 1) from the entry where nothing is crowded; every number from ``ablation.json``,
the words in ``templates/protocol.md``. Curvature totals are rad."""

from __future__ import annotations

from typing import Any

from .aggregate import median
from .text import fill, run_note, seed_text, spread, table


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
        spent_text = (
            fill(
                "protocol",
                "ablation-spent",
                curvature=f"{median(totals):.2f}",
                ratio=f"{median(totals) / bound:.1f}",
                bound=f"{bound:.2f}",
                within=sum(r["within_bound"] for r in free),
                reached=len(totals),
            )
            if totals
            else fill("protocol", "ablation-spent-none")
        )
        sentences.append(
            fill(
                "protocol",
                "ablation-finding",
                scenario=name,
                as_run=f"{reached[as_run]:g}",
                lifted=f"{median([r['reached'] for r in free]):g}",
                segments=free[0]["segments"],
                spent=spent_text,
                longer=f"{reached[longer]:g}",
            )
        )
    return " ".join(sentences)


def ablation_block(raw: dict[str, Any]) -> list[str]:
    """The ablation's paragraphs and table."""
    settings = raw["settings"]
    intro = fill(
        "protocol",
        "ablation-intro",
        channels=settings["channels"],
        order=settings["order"],
        seeds=seed_text(settings["seeds"]),
        lifted=f"{settings['lifted_total_curvature']:g}",
    )
    note = run_note(raw, seed_text(settings["seeds"]))
    return [intro, note, ablation_table(raw), ablation_findings(raw)]
