"""``ribbonplan view SCENARIO PLAN [--html F] [--png F] [--dwells DWELLS.json]``: write the
viewer outputs of any plan (not verified; unsolved ribbons are left out); with ``--dwells`` the
page also shows the isodose surfaces of those dwells (100 % and 150 % of their prescription)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ribbonplan.dose.dwells import read_dwell_plan
from ribbonplan.errors import OutputError
from ribbonplan.pipeline import view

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
    dwells = None if args.dwells is None else read_dwell_plan(args.dwells)
    written = view(problem, plan, html=html, png=png, dwells=dwells)
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK
