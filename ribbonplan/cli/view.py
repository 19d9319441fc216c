"""``ribbonplan view SCENARIO PLAN [--html F] [--png F] [--dwells DWELLS.json]``: write the
viewer outputs of any plan (not verified; unsolved ribbons are left out); with ``--dwells`` the
page also shows the isodose surfaces of those dwells (100 % and 150 % of their prescription)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ribbonplan.dose.dwells import check_dwells, read_dwell_plan
from ribbonplan.dose.grid import plan_dose_grid
from ribbonplan.errors import OutputError
from ribbonplan.exporters.picture import write_png
from ribbonplan.exporters.view import (
    ISODOSE_SPACING,
    IsodoseView,
    RibbonView,
    ribbon_views,
    write_html,
)
from ribbonplan.io.files import write_atomically
from ribbonplan.problem import Problem

from .common import EXIT_OK, check_output, flags_of, load_plan, load_problem, scenario_arguments

#: The options of the library parameters its errors may name.
FLAGS = flags_of("dwells", "lumen")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--channels``, ``--html`` and ``--png``."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument(
        "--html",
        metavar="F",
        help="self-contained interactive page to write (default: PLAN with .html "
        "when neither --html nor --png is given)",
    )
    parser.add_argument("--png", metavar="F", help="static picture to write")
    parser.add_argument(
        "--dwells",
        type=Path,
        metavar="DWELLS.json",
        help="dwell times (ribbonplan/dwell-1, as `ribbonplan dose` writes them): the page also "
        "shows the 100%% and 150%% isodose surfaces",
    )


def run(args: argparse.Namespace) -> int:
    """Write the page and/or the picture; the page beside the plan when neither is named."""
    problem = load_problem(args)
    plan = load_plan(args, problem)
    html, png = args.html, args.png
    if html is None and png is None:
        html = str(Path(args.plan).with_suffix(".html"))
    for option, path in (("--html", html), ("--png", png)):
        if path is not None:
            check_output(args, problem, path, option)
    if html is not None and png is not None and Path(html).resolve() == Path(png).resolve():
        raise OutputError("--png", f"{png!r} is also the --html file")
    views = ribbon_views(problem, plan)
    isodose = None if args.dwells is None else _isodose(problem, views, args.dwells)
    written = []
    if html is not None:
        written.append(
            write_atomically(Path(html), lambda p: write_html(problem, plan, p, views, isodose))
        )
    if png is not None:
        written.append(write_atomically(Path(png), lambda p: write_png(problem, plan, p, views)))
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def _isodose(problem: Problem, views: list[RibbonView], path: Path) -> IsodoseView:
    """The dose of the dwells in ``path`` on the viewer's grid; an :class:`InputError` naming
    ``--dwells`` unless they belong to this scenario and the channels of ``views``
    (:func:`ribbonplan.dose.dwells.check_dwells`)."""
    dwells = read_dwell_plan(path)
    check_dwells(problem, [c for view in views for c in view.channels], dwells)
    grid = plan_dose_grid(problem, dwells, ISODOSE_SPACING)
    return IsodoseView(grid, dwells.prescription)
