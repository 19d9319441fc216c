"""The report's sections on Fig. 10 (the narrow passage) and Fig. 11 (two homotopy classes),
from the raw results (their words in ``templates/narrow.md`` and ``templates/homotopy.md``)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ribbonplan.status import OPTIMIZED

from . import figures
from .aggregate import Run, maximum, median, outcome, runs_of
from .text import count, figure_link, fill, run_note, seconds, seed_text, table

NARROW_HEADER = (
    "method",
    "success",
    "median s (successes)",
    "worst s (successes)",
    "worst s (all)",
    "median objective rad²",
)


def narrow_rows(runs: Sequence[Run], straight: dict[str, Any]) -> list[list[str]]:
    """The rows of the Fig. 10 table: RRT, RRT + optimization, optimization alone."""
    solved = [r for r in runs if r.rrt_ok]
    optimized = [r for r in solved if r.opt_ok()]
    found = straight["verified"] and straight["status"] == OPTIMIZED
    objective = "-" if straight["objective"] is None else f"{straight['objective']:.4f}"
    return [
        [
            "RRT",
            count([r.rrt_ok for r in runs]),
            seconds(median([r.rrt_time for r in solved])),
            seconds(maximum([r.rrt_time for r in solved])),
            seconds(max(r.rrt_time for r in runs)),
            f"{median([r.rrt_totals.objective for r in solved]):.3f}",
        ],
        [
            "RRT + optimization",
            count([r.opt_ok() for r in solved]),
            seconds(median([r.opt().time for r in optimized])),
            seconds(maximum([r.opt().time for r in optimized])),
            "-",
            f"{median([r.opt().objective for r in optimized]):.4f}",
        ],
        [
            "optimization from a straight line (no seed)",
            "1/1" if found else "0/1",
            seconds(straight["time"]),
            "-",
            "-",
            f"{objective} ({straight['status']}, "
            f"{'verified' if straight['verified'] else 'INVALID'})",
        ],
    ]


def section_narrow(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """Fig. 10: success of the RRT over seeds on the narrow passage."""
    raw = results.get("narrow")
    if raw is None:
        return None
    runs, straight, limit = runs_of(raw["runs"]), raw["straight"], raw["settings"]["time_limit"]
    parts = [
        fill("narrow", "section", scenario=raw["scenario"], limit=f"{limit:g}"),
        table(NARROW_HEADER, narrow_rows(runs, straight)),
        run_note(raw, seed_text(raw["settings"]["seeds"])),
        narrow_iterations(runs),
    ]
    path = figures.fig10(raw, out / "figures")
    if path is not None:
        parts.append(figure_link(out, path, "narrow", "figure"))
    solved = [r for r in runs if r.rrt_ok]
    found = straight["verified"] and straight["status"] == OPTIMIZED
    paper = fill(
        "narrow",
        "paper",
        limit=f"{limit:g}",
        solved=len(solved),
        seeds=len(runs),
        optimized=sum(r.opt_ok() for r in solved),
        straight="also found a verified ribbon" if found else "found none",
        status=straight["status"],
        scenario=raw["scenario"],
    )
    parts.append(paper)
    if "slots" in results:
        parts.append(slots_text(results["slots"]))
    return "\n\n".join(parts)


SLOTS_HEADER = ("slot", "budget s", "solved in budget", "median s (CPU)", "worst s (CPU)")


def slots_text(raw: dict[str, Any]) -> str:
    """Narrower slots: the full pipeline's success within each slot's budget."""
    rows = []
    for name in dict.fromkeys(r["scenario"] for r in raw["runs"]):
        runs = [r for r in raw["runs"] if r["scenario"] == name]
        rows.append(
            [
                f"`{name}`",
                f"{runs[0]['budget']:g}",
                count([r["solved"] for r in runs]),
                f"{seconds(median([r['seconds'] for r in runs]))} "
                f"({seconds(median([r['cpu_seconds'] for r in runs]))})",
                f"{seconds(max(r['seconds'] for r in runs))} "
                f"({seconds(max(r['cpu_seconds'] for r in runs))})",
            ]
        )
    return fill(
        "narrow",
        "slots",
        table=table(SLOTS_HEADER, rows),
        note=run_note(raw, seed_text(raw["settings"]["seeds"])),
    )


def narrow_iterations(runs: Sequence[Run]) -> str:
    """One line: the RRT's iterations, restarts and failure reasons over the seeds."""
    ribbons = [r.rrt_ribbons[0] for r in runs]
    reasons = Counter(r["status"] for r in ribbons)
    return fill(
        "narrow",
        "iterations",
        iterations=f"{median([r['iterations'] for r in ribbons]):.0f}",
        restarts=f"{median([r['restarts'] for r in ribbons]):.0f}",
        most_restarts=max(r["restarts"] for r in ribbons),
        outcomes=", ".join(f"{k} {v}" for k, v in sorted(reasons.items())),
    )


# ------------------------------------------------------------------------------ Fig. 11

HOMOTOPY_HEADER = (
    "class (r1, r2)",
    "RRT seeds",
    "RRT median objective rad²",
    "optimized seeds",
    "optimized median objective rad²",
    "optimized median total curvature rad",
)


def classes(runs: Sequence[Run]) -> tuple[dict[int, tuple], dict[int, tuple]]:
    """Every seed's classes: of the RRT ribbons, and of the optimized ones (if optimized)."""
    before = {r.seed: r.rrt_sides() for r in runs}
    after = {r.seed: r.opt().sides() for r in runs if r.modes}
    return before, after


def section_homotopy(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """Fig. 11: the homotopy classes the two ribbons end in, over seeds."""
    raw = results.get("homotopy")
    if raw is None:
        multi = results.get("multistart")
        heading = fill("homotopy", "heading", scenario="homotopy")
        return None if multi is None else f"{heading}\n\n{multistart_text(multi)}"
    runs = runs_of(raw["runs"])
    before, after = classes(runs)
    parts = [
        fill("homotopy", "heading", scenario=raw["scenario"]),
        fill(
            "homotopy",
            "intro",
            z=f"{raw['plane_z']:g}",
            limit=f"{raw['settings']['time_limit']:g}",
        ),
        homotopy_table(runs, before, after),
        run_note(raw, seed_text(raw["settings"]["seeds"])),
        homotopy_summary(runs, before, after),
    ]
    path = figures.fig11(raw, out / "figures")
    if path is not None:
        parts.append(figure_link(out, path, "homotopy", "figure"))
    parts.append(homotopy_discussion(raw, runs, after))
    if "multistart" in results:
        parts.append(multistart_text(results["multistart"]))
    return "\n\n".join(parts)


def multistart_text(raw: dict[str, Any]) -> str:
    """The multi-start run: how often the kept plan ends on opposite sides."""
    runs = raw["runs"]
    starts = raw["settings"]["starts"]
    kept = [outcome(tuple(r["sides"])) for r in runs]
    single = [outcome(tuple(r["starts"][0]["sides"])) for r in runs]
    opposite = [r["objective"] for r, k in zip(runs, kept, strict=True) if k == "opposite"]
    seeds = seed_text(raw["settings"]["seeds"])
    sentences = [
        fill(
            "homotopy",
            "multistart",
            starts=starts,
            seeds=seeds,
            opposite=kept.count("opposite"),
            runs=len(runs),
            verified=count([r["verified"] for r in runs]),
            first=single.count("opposite"),
        )
    ]
    if opposite:
        sentences.append(
            fill(
                "homotopy",
                "multistart-objective",
                objective=f"{median(opposite):.4f}",
                starts=starts,
                seconds=seconds(median([r["seconds"] for r in runs])),
            )
        )
    return " ".join(sentences) + "\n\n" + run_note(raw, seeds)


def homotopy_table(runs: Sequence[Run], before: dict, after: dict) -> str:
    """Class counts for the RRT and after optimization, with objectives."""
    rows = []
    for key in sorted(set(before.values()) | set(after.values())):
        rrt_seeds = [r for r in runs if before[r.seed] == key]
        opt_seeds = [r for r in runs if after.get(r.seed) == key]
        rows.append(
            [
                f"{outcome(key)} ({', '.join(key)})",
                str(len(rrt_seeds)),
                f"{median([r.rrt_totals.objective for r in rrt_seeds]):.3f}",
                str(len(opt_seeds)),
                f"{median([r.opt().objective for r in opt_seeds]):.4f}",
                f"{median([r.opt().totals.curvature for r in opt_seeds]):.2f}",
            ]
        )
    return table(HOMOTOPY_HEADER, rows)


def homotopy_summary(runs: Sequence[Run], before: dict, after: dict) -> str:
    """Success counts, times and class changes."""
    optimized = [r for r in runs if r.opt_ok()]
    changed = [s for s in after if outcome(after[s]) != outcome(before[s])]
    return fill(
        "homotopy",
        "summary",
        rrt_ok=count([r.rrt_ok for r in runs]),
        rrt_median=seconds(median([r.rrt_time for r in runs])),
        rrt_worst=seconds(max(r.rrt_time for r in runs)),
        optimized=len(optimized),
        tried=len(after),
        opt_median=seconds(median([r.opt().time for r in optimized])),
        opt_worst=seconds(maximum([r.opt().time for r in optimized])),
        changed=len(changed),
        which=f" ({', '.join(map(str, changed))})" if changed else "",
    )


def homotopy_discussion(raw: dict[str, Any], runs: Sequence[Run], after: dict) -> str:
    """The Fig. 11 comparison with the paper, from the numbers."""
    by = {
        kind: [r.opt().objective for r in runs if r.opt_ok() and outcome(after[r.seed]) == kind]
        for kind in ("opposite", "same")
    }
    sentences = [fill("homotopy", "paper", opposite=len(by["opposite"]), same=len(by["same"]))]
    if by["opposite"] and by["same"]:
        worse = median(by["same"]) > median(by["opposite"])
        sentences.append(
            fill(
                "homotopy",
                "same-side-worse" if worse else "same-side-not-worse",
                opposite=f"{median(by['opposite']):.4f}",
                same=f"{median(by['same']):.4f}",
            )
        )
    sentences.append(fill("homotopy", "poses", scenario=raw["scenario"]))
    return " ".join(sentences)
