"""``ribbonplan design SCENARIO --out DIR``: place the dwell groups from the dose, plan and
verify their ribbons, dose them, and write the designed scenario, its plan, its dose and the
design's report (:mod:`ribbonplan.design`). When the organ limits leave V100 below
``--min-v100`` (95 % by default), the command names the binding limit and the V100 it
reached, writes nothing and exits 6, unless ``--allow-missed-limits``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ribbonplan import checks
from ribbonplan.design import DesignOptions, design
from ribbonplan.design.output import output_names, write_design
from ribbonplan.evaluation.dose import check_limits_met

from .common import (
    EXIT_OK,
    check_output,
    flags_of,
    integer,
    load_problem,
    naming_file,
    number,
    quiet_argument,
    stdout_console,
    warn_if_missed,
)

#: The options of the library parameters its errors may name.
FLAGS = flags_of("workers", "scheduler", "min_v100", "allow_missed_limits")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, ``--out``, ``--seed``, ``--time-limit``, ``--workers``, ``--scheduler``,
    ``--min-v100``, ``--allow-missed-limits`` and ``-q``."""
    defaults = DesignOptions()
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario with a design block")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    parser.add_argument(
        "--seed",
        type=integer,
        default=defaults.seed,
        help=f"RRT seed of the first routing start (default {defaults.seed})",
    )
    parser.add_argument(
        "--time-limit",
        type=number,
        default=defaults.time_limit,
        metavar="S",
        help=f"RRT seconds per ribbon and start (default {defaults.time_limit:g})",
    )
    parser.add_argument(
        "--workers",
        type=integer,
        default=defaults.workers,
        metavar="N",
        help="processes for the candidates and the routing starts (default 1: in this "
        "process); the design does not depend on it",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run them on the Dask cluster of this scheduler (needs ribbonplan[dask])",
    )
    parser.add_argument(
        "--min-v100",
        type=number,
        default=defaults.min_v100,
        metavar="F",
        help="least V100 (fraction) the organ limits may leave the design's dose "
        f"(default {defaults.min_v100:g})",
    )
    parser.add_argument(
        "--allow-missed-limits",
        action="store_true",
        help="write the design even when the organ limits leave V100 below --min-v100",
    )
    quiet_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Design, refuse missed limits, write the folder, summarise."""
    checks.positive(args.time_limit, "--time-limit", "s")
    if args.workers is not None:
        checks.at_least(args.workers, 1, "--workers", "processes")
    problem = load_problem(args, design=True)
    check_output(args, problem, args.out, folder=True, writes=output_names(problem.name))
    options = DesignOptions(
        seed=args.seed,
        time_limit=args.time_limit,
        workers=args.workers,
        scheduler=args.scheduler,
        min_v100=args.min_v100,
    )
    say = None if args.quiet else (lambda text: print(f"design: {text}", file=sys.stderr))
    with naming_file(problem.source):
        result = design(problem, options, say)
        check_limits_met(result.dose, args.allow_missed_limits)
        written = write_design(problem, result, args.out)
    warn_if_missed(result.dose, FLAGS)
    if not args.quiet:
        _summarise(result, written)
    return EXIT_OK


def _summarise(result, written: list[Path]) -> None:
    from rich.table import Table

    console = stdout_console()
    dose = result.dose.to_dict()
    table = Table(title="Designed ribbons")
    for column in ("ribbon", "channels", "dwell length mm", "channels loaded", "time s"):
        table.add_column(column)
    for spec in result.problem.ribbons:
        mine = [d for d in result.dose.dwells.dwells if d.ribbon == spec.name]
        loaded = len({d.channel for d in mine if d.time > 0})
        total = sum(d.time for d in mine)
        table.add_row(
            spec.name, str(spec.channels), f"{spec.dwell_length:g}", str(loaded), f"{total:.1f}"
        )
    console.print(table)
    every, normal = dose["statistics"]["all"], dose["normal_tissue"]
    organs = "; ".join(
        f"{o['name']} D2cc {o['D2cc']:.2f} Gy (limit {o['limit_D2cc']})" for o in dose["organs"]
    )
    console.print(
        f"V100 {every['V100']:.1%}, D90 {every['D90']:.2f} Gy, normal tissue "
        f"{normal['V100_cc']:.1f} cm^3 at the prescription, mucosa at >= 200 % "
        f"{dose['mucosa']['V200']:.1%}, total time {dose['total_time']:.0f} s"
        + (f"; {organs}" if organs else ""),
        highlight=False,
    )
    console.print("wrote " + ", ".join(str(path) for path in written), highlight=False)
