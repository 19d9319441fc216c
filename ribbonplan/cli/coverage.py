"""``ribbonplan coverage SCENARIO PLAN``: tumour coverage by the dwell points of a plan."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from rich.table import Table

from ribbonplan.errors import InputError
from ribbonplan.evaluation.coverage import coverage

from .common import (
    EXIT_OK,
    load_plan,
    load_problem,
    naming_file,
    number,
    scenario_arguments,
    stdout_console,
)

DEFAULT_COVERAGE_RADIUS = 21.0  # mm, the paper's headline radius (Sec. VII-B)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--channels``, ``--eps`` and ``--json``."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument(
        "--eps",
        type=number,
        nargs="+",
        default=[DEFAULT_COVERAGE_RADIUS],
        metavar="E",
        help=f"coverage radii in mm (default {DEFAULT_COVERAGE_RADIUS:g})",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    """Covered fractions at each radius, the curve and eps_100."""
    if any(not math.isfinite(e) or e < 0 for e in args.eps):
        raise InputError("--eps", f"radii must be finite and non-negative, got {args.eps}")
    problem = load_problem(args)
    plan = load_plan(args, problem)
    with naming_file(problem.source):
        result = coverage(problem, plan)
    defined = result.tumour_points > 0  # else every fraction is undefined (null), not 100 %
    if args.json:
        fractions = result.fraction(np.asarray(args.eps))
        print(
            json.dumps(
                {
                    "coverage": [
                        {"eps": e, "fraction": float(f) if defined else None}
                        for e, f in zip(args.eps, fractions, strict=True)
                    ],
                    "eps_100": result.eps_100
                    if defined and math.isfinite(result.eps_100)
                    else None,
                    "tumour_points": result.tumour_points,
                    "dwell_points": result.dwell_points,
                },
                indent=1,
            )
        )
        return EXIT_OK
    console = stdout_console()
    if not defined:
        console.print(
            f"no point of the {problem.coverage_grid:g} mm grid lies inside a tumour "
            f"({len(problem.tumors)} tumours); {result.dwell_points} dwell points: coverage is "
            "undefined"
        )
        return EXIT_OK
    console.print(
        f"{result.tumour_points} tumour points (grid {problem.coverage_grid:g} mm), "
        f"{result.dwell_points} dwell points; eps_100 = {result.eps_100:.2f} mm"
    )
    table = Table(title="Coverage")
    table.add_column("eps mm")
    table.add_column("covered")
    radii = sorted(set(args.eps) | set(_curve_radii(result.eps_100)))
    for eps, fraction in zip(radii, result.fraction(np.asarray(radii)), strict=True):
        table.add_row(f"{eps:g}", f"{100 * fraction:.1f} %")
    console.print(table)
    return EXIT_OK


def _curve_radii(eps_100: float) -> list[float]:
    """Radii of the coverage curve: every 2 mm up to full coverage."""
    top = eps_100 if math.isfinite(eps_100) else 50.0
    return [float(e) for e in np.arange(0.0, top + 2.0, 2.0)]
