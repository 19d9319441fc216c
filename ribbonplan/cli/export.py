"""``ribbonplan export SCENARIO PLAN --out DIR``: verify, then write every output."""

from __future__ import annotations

import argparse
import logging
import sys

from ribbonplan.errors import InputError
from ribbonplan.exporters import OUTPUT_NAMES, ExportOptions, ThinWallError
from ribbonplan.pipeline import InvalidPlanError, export
from ribbonplan.printing import profile_with
from ribbonplan.schema import Printing

from .common import (
    EXIT_INVALID_PLAN,
    EXIT_NOT_PRINTABLE,
    EXIT_NOT_SOLVED,
    EXIT_OK,
    check_output,
    flags_of,
    load_plan,
    load_problem,
    naming_plan,
    number,
    scenario_arguments,
    stdout_console,
    with_options,
)
from .report import print_export_report, print_report

log = logging.getLogger("ribbonplan")


#: The options of the library parameters its errors may name.
FLAGS = flags_of("lumen", "transfer_tube", "allow_thin_walls")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--channels``, ``--out``, the printing profile's overrides and
    ``--allow-thin-walls``."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write into")
    defaults = Printing()
    for name, what in (
        ("catheter", "catheter diameter"),
        ("lumen", "lumen diameter cut"),
        ("min_wall", "least printable wall"),
    ):
        parser.add_argument(
            f"--{name.replace('_', '-')}",
            type=number,
            metavar="MM",
            help=f"{what} in mm (default: the scenario's printing block, else "
            f"{getattr(defaults, name):g})",
        )
    parser.add_argument(
        "--transfer-tube",
        type=number,
        default=0.0,
        metavar="L",
        help="transfer tube length in mm, from the afterloader to the entry face, added to "
        "the inner and effective lengths of channels.csv (default 0: not given)",
    )
    parser.add_argument(
        "--allow-thin-walls",
        action="store_true",
        help="export even when a wall is thinner than the printing profile's min wall",
    )


def run(args: argparse.Namespace) -> int:
    """Verify and export; exit 3 (nothing written) when the plan breaks a rule, 5 (nothing
    written) when a wall would be thinner than the profile's least wall, 4 when some ribbons
    are unsolved (the solved ones are exported)."""
    problem = load_problem(args)
    check_output(args, problem, args.out, folder=True, writes=OUTPUT_NAMES)
    plan = load_plan(args, problem, ribbons=False)
    printing = _profile(args, problem.scenario.printing)
    console = stdout_console()
    try:
        with naming_plan(args):
            options = ExportOptions(
                printing=printing,
                allow_thin_walls=args.allow_thin_walls,
                transfer_tube=args.transfer_tube,
            )
            exported = export(problem, plan, args.out, options=options)
    except InvalidPlanError as error:
        print_report(error.report, console)
        console.print("nothing exported: the plan breaks the rules above", markup=False)
        return EXIT_INVALID_PLAN
    except ThinWallError as error:
        print(f"ribbonplan export: error: {with_options(str(error), FLAGS)}", file=sys.stderr)
        return EXIT_NOT_PRINTABLE
    print_export_report(exported, console)
    for name in exported.skipped:
        log.warning("ribbon %s is not solved and was not exported", name)
    return EXIT_NOT_SOLVED if exported.skipped else EXIT_OK


def _profile(args: argparse.Namespace, scenario_profile: Printing) -> Printing:
    """The scenario's printing profile with the command line's overrides (mm)."""
    try:
        return profile_with(scenario_profile, args.catheter, args.lumen, args.min_wall)
    except ValueError as error:
        field, _, problem = str(error).partition(": ")
        raise InputError(f"--{field.replace('_', '-')}", problem) from None
