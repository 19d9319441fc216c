"""The report's sections on implant-fig8: Fig. 8 and Table I, and Sec. VII-B with Fig. 9
(coverage of ribbons and single channels), from the raw results (their words in
``templates/table1.md`` and ``templates/coverage.md``)."""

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
    fill,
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
        fill(
            "table1",
            "section",
            scenario=raw["scenario"],
            seeds=len(options["seeds"]),
            limit=f"{options['time_limit']:g}",
            attempts=options["rrt_attempts"],
        ),
        markdown_table(TABLE1_HEADER, [table1_row(entry) for entry in raw["counts"]]),
        run_note(raw, seed_text(options["seeds"])),
        figure_link(out, figures.table1_plot(raw, folder), "table1", "times-figure"),
    ]
    path = figures.fig8(raw, folder)
    if path is not None:
        parts.append(figure_link(out, path, "table1", "fig8-figure"))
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
        return fill(
            "table1", "too-many-invalid", channels=channels, scenario=raw["scenario"], error=error
        )
    return fill("table1", "too-many-valid", channels=channels)


def table1_discussion(raw: dict[str, Any]) -> str:
    """The Table I comparison with the paper, from the numbers."""
    channels, rrt, opt = table1_times(raw)
    rrt_ratio = [PAPER_RRT[c] / t for c, t in zip(channels, rrt, strict=True)]
    opt_ratio = [PAPER_OPT[c] / t for c, t in zip(channels, opt, strict=True)]
    runs = [run for entry in raw["counts"] for run in runs_of(entry["runs"])]
    ok = sum(r.opt_ok() for r in runs)
    its = median([r.opt().iterations for r in runs if r.opt_ok()])
    low, high = channels[0], channels[-1]
    return fill(
        "table1",
        "paper",
        paper_rrt_low=str(PAPER_RRT[low]),
        low=low,
        plural="s" if low > 1 else "",
        paper_rrt_high=str(PAPER_RRT[high]),
        high=high,
        paper_opt_low=str(PAPER_OPT[low]),
        paper_opt_high=str(PAPER_OPT[high]),
        rrt_low=seconds(rrt[0]),
        rrt_high=seconds(rrt[-1]),
        rrt_range=range_text(rrt, 2),
        counts=words(len(channels)),
        rrt_ratio=range_text(rrt_ratio, 0),
        opt_low=seconds(opt[0]),
        opt_high=seconds(opt[-1]),
        opt_range=range_text(opt, 2),
        opt_ratio=range_text(opt_ratio, 0),
        ok=ok,
        runs=len(runs),
        iterations=f"{its:.0f}",
        scenario=raw["scenario"],
        high_words=words(high),
        too_many=too_many_channels(raw),
    )


def section_coverage(results: dict[str, dict[str, Any]], out: Path) -> str | None:
    """Sec. VII-B: coverage of ribbons versus single channels in both orders."""
    cov, base = results.get("coverage"), results.get("baseline")
    if cov is None or base is None:
        return None
    folder = out / "figures"
    counts = channel_counts(base)
    parts = [
        fill(
            "coverage",
            "section",
            grid=f"{cov['grid']:g}",
            source=f"{cov['source_length']:g}",
            scenario=cov["scenario"],
            margin=str(base["settings"]["margin"]),
            limit=f"{base['settings']['time_limit']:g}",
            few=counts["few"],
            few_total=counts["few_total"],
            many=counts["many"],
            many_total=counts["many_total"],
        ),
        coverage_table(cov, base),
        coverage_note(cov, base),
        figure_link(out, figures.coverage_plot(cov, base, folder), "coverage", "curves-figure"),
        figure_link(out, figures.fig9(cov, base, folder), "coverage", "fig9-figure"),
        coverage_discussion(cov, base),
        *dose_view(cov, base),
    ]
    return "\n\n".join(parts)


def channel_counts(base: dict[str, Any]) -> dict[str, str | int]:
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
        return fill("coverage", "spheres", count=words(len(shapes)), radius=f"{radii.pop():g}")
    return fill("coverage", "tumours", count=words(len(shapes)))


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
    points = fill(
        "coverage",
        "tumour-points",
        points=tumour,
        grid=f"{cov['grid']:g}",
        tumours=tumour_text(cov),
    )
    return f"{markdown_table(header, rows)}\n\n{points}"


def coverage_discussion(cov: dict[str, Any], base: dict[str, Any]) -> str:
    """The Sec. VII-B comparison with the paper, from the numbers."""
    ribbons, single = ribbons_by_channels(cov), single_by_case(base)
    few, many = (ribbons[c] for c in BASELINE_CHANNELS)
    at = {c: fraction(ribbons[c]["coverage"], EPS_HEADLINE) for c in BASELINE_CHANNELS}
    lost = {case: [e["ribbons"] - e["solved"] for e in entries] for case, entries in single.items()}
    failures = [
        fill("coverage", "unsolved", channels=c, order=o, unsolved=spread(v, lambda x: f"{x:g}"))
        for (c, o), v in lost.items()
    ]
    every = all(e["solved"] == e["ribbons"] for entries in single.values() for e in entries)
    same = all(
        same_coverage(e["coverage"], ribbons[c]["coverage"])
        for (c, _), entries in single.items()
        for e in entries
    )
    counts = channel_counts(base)
    sentences = [
        fill(
            "coverage",
            "paper",
            many_coverage=percent(at[many["channels"]]),
            many=counts["many"],
            many_eps=f"{many['coverage']['eps_100']:.1f}",
            few_coverage=percent(at[few["channels"]]),
            few=counts["few"],
            few_eps=f"{few['coverage']['eps_100']:.1f}",
            unsolved="; ".join(failures),
        ),
        fill("coverage", "all-reached" if every and same else "some-lost"),
    ]
    if at[many["channels"]] < PAPER_COVERAGE["ribbons"] and many["solved"] == many["ribbons"]:
        sentences.append(fill("coverage", "shortfall"))
    return " ".join([*sentences, fill("coverage", "our-baseline")])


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
    dose = cov["settings"]["dose"]
    intro = fill(
        "coverage",
        "dose-intro",
        source=dose["source"],
        air_kerma_strength=f"{dose['air_kerma_strength']:g}",
        step=f"{dose['step']:g}",
        prescription=f"{dose['prescription']:g}",
    )
    return [
        intro,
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
            fill(
                "coverage",
                "dose-count",
                channels=words(channels),
                v100=percent(ours["V100"]),
                d90=f"{ours['D90']:.2f}",
                v100_gap=f"{gap * 100:.1f}",
                d90_gap=f"{d90:.2f}",
            )
        )
    text = fill("coverage", "dose-paper", counts="; ".join(parts))
    plans = [*ribbons.values(), *(e for group in single.values() for e in group)]
    if not all(e["solved"] == e["ribbons"] for e in plans):
        return " ".join([text, fill("coverage", "dose-lost")])
    alike = "are the same, and so is the dose" if equal else "nearly coincide, and so does the dose"
    return " ".join([text, fill("coverage", "dose-solved", alike=alike)])
