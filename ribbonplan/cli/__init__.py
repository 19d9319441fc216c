"""The ``ribbonplan`` command line: a thin layer over the Python API.

Each command lives in a module of its own (``inspect``, ``verify``, ``coverage``, ``plan``,
``baseline``, ``export``, ``view``, ``tg43``, ``dose``, ``dicom``) with
``add_arguments(parser)`` and ``run(args)``; only the module of the command given is imported,
so ``ribbonplan --help`` starts at once and ``verify`` never loads the plotting libraries.

Exit codes (every command):
    0  success (``verify``: every solved ribbon is valid)
    1  bad input: the scenario or plan is missing or invalid, or an option value is unusable,
       or an output path is unusable (an input, a folder for a file, not writable), or the work
       asked for is past a limit of ``ribbonplan.limits`` (one line on stderr names the file,
       the field or option and the problem)
    2  bad usage (unknown option, missing argument)
    3  ``verify``, ``export`` and ``dicom``: the plan breaks at least one rule (``export`` and
       ``dicom`` write nothing)
    4  ``plan`` and ``baseline``: not every ribbon was solved (the plan is still written,
       with the failed ribbons marked ``failed`` and their reasons); ``export`` and
       ``dicom``: the plan has unsolved ribbons (the solved ones are written)
    5  ``export``: a wall would be thinner than the printing profile's least wall (nothing
       is written; ``--allow-thin-walls`` exports anyway)
    6  ``dose`` and ``design``: the organs' D2cc limits leave V100 below the least asked for
       (nothing is written; ``--allow-missed-limits`` writes the plan, which keeps every
       limit)

Errors of the library name its parameters (``prescription``, ``weights.mucosa``); a command
module's ``FLAGS`` table maps them to its options, so the one line names the option.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from importlib import import_module

from ribbonplan import __version__
from ribbonplan.errors import InputError, RibbonplanError, printable
from ribbonplan.io.builtin import builtin_scenarios
from ribbonplan.limits import WorkLimits, set_work_limits, work_limits

from .common import WORK_LIMIT_FLAGS, exit_code_of, integer, with_options

#: Every command, with its one-line help; ``ribbonplan.cli.<command>`` implements it.
COMMANDS: dict[str, str] = {
    "inspect": "summarise a scenario or report why it is invalid",
    "verify": "check a plan against every rule of the contract",
    "coverage": "tumour coverage by the dwell points of a plan",
    "plan": "plan the scenario's ribbons and write a verified plan",
    "export": "write STL solids, 3D Slicer markups, channels.csv and the viewer for a plan",
    "view": "write an interactive 3D page and/or a picture of a plan",
    "baseline": "plan every channel as its own one-channel ribbon (Garg et al.'s single channels)",
    "dose": "optimized dwell times, tumour dose statistics and DVH of a plan (TG-43)",
    "tg43": "TG-43 dose rate per U of one source at along-away points (CSV in, CSV out)",
    "dicom": "write the implant, its channels and the plan as DICOM-RT (CT, RTSTRUCT, RTPLAN, "
    "RTDOSE)",
    "design": "place the dwell groups from the dose, then plan, verify and dose their ribbons",
    "import": "a CT series and its RT Structure Set as a scenario for ribbonplan design",
}
#: The module of a command whose name is not a module's (``import`` is a keyword).
MODULES = {"import": "import_study"}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; the arguments of ``command`` only (its module is imported), so
    that the top-level help needs none of the commands' modules."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    _work_limit_arguments(common)
    parser = argparse.ArgumentParser(
        prog="ribbonplan",
        description="Plan curvature- and torsion-constrained ribbons of channels inside 3D "
        "printed brachytherapy implants. Millimetres and radians throughout.",
        epilog=f"Built-in scenarios: {', '.join(builtin_scenarios())}.",
        parents=[common],
    )
    parser.add_argument("--version", action="version", version=f"ribbonplan {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        sub = commands.add_parser(name, parents=[common], help=help_text, description=help_text)
        if name == command:
            module = import_module(f"ribbonplan.cli.{MODULES.get(name, name)}")
            module.add_arguments(sub)
            sub.set_defaults(run=module.run, flags=getattr(module, "FLAGS", {}))
    return parser


def _work_limit_arguments(parser: argparse.ArgumentParser) -> None:
    """``--max-sweep-samples``, ``--max-grid-points``, ... (:data:`~.common.WORK_LIMIT_FLAGS`,
    ribbonplan.limits)."""
    defaults = WorkLimits()
    for name, option in WORK_LIMIT_FLAGS.items():
        parser.add_argument(
            option,
            type=integer,
            metavar="N",
            default=argparse.SUPPRESS,
            help=f"work limit: most {name.replace('_', ' ')} (default {getattr(defaults, name)})",
        )


def _set_work_limits(args: argparse.Namespace) -> None:
    """Apply the work-limit options given; :class:`InputError` for a count below 1."""
    given = {}
    for name, option in WORK_LIMIT_FLAGS.items():
        value = getattr(args, option.removeprefix("--").replace("-", "_"), None)
        if value is not None and value < 1:
            raise InputError(option, f"must be a count >= 1, got {value}")
        given[name] = value
    set_work_limits(**given)


def _with_flag(error: RibbonplanError, flags: dict[str, str]) -> RibbonplanError:
    """``error`` naming options where it names library parameters: its field when ``flags``
    holds it, and its words as :func:`~.common.with_options` puts them."""
    if not isinstance(error, InputError):
        return error
    field = flags.get(error.field, error.field)
    return type(error)(field, with_options(error.problem, flags), error.file)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ribbonplan`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((word for word in argv if word in COMMANDS), None)
    args = build_parser(command).parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    before = work_limits()
    try:
        _set_work_limits(args)
        return args.run(args)
    except RibbonplanError as error:
        shown = _with_flag(error, args.flags)
        print(f"ribbonplan {args.command}: error: {printable(str(shown))}", file=sys.stderr)
        return exit_code_of(error)
    finally:
        set_work_limits(**vars(before))
