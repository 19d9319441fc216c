"""``ribbonplan dose SCENARIO PLAN --out DIR``: optimized dwell times and the clinic's report.

One call of :func:`ribbonplan.pipeline.export_dose`: the dose of
:func:`ribbonplan.evaluation.dose.plan_dose`, its folder written all or nothing. When the organ
limits leave V100 below ``--min-v100``, the command names the binding limit and the V100 it
reached, writes nothing and exits 6, unless ``--allow-missed-limits``. Units: mm, s, Gy, U.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ribbonplan.dose.dwells import DEFAULT_AIR_KERMA, DEFAULT_PRESCRIPTION, DEFAULT_SOURCE
from ribbonplan.dose.optimize import Weights
from ribbonplan.evaluation.dose import DEFAULT_MIN_DWELL_TIME, DEFAULT_MIN_V100, STEPS, DoseOptions
from ribbonplan.exporters.dose_folder import OUTPUT_NAMES, report_tables

from .common import (
    EXIT_OK,
    check_output,
    flags_of,
    load_plan,
    load_problem,
    naming_file,
    number,
    scenario_arguments,
    stdout_console,
    warn_if_missed,
)

#: The option of each weight of :class:`ribbonplan.dose.optimize.Weights` and its help.
WEIGHT_OPTIONS = {
    "under": ("--under-weight", "tumour under-dose below P (mean over the tumour points)"),
    "hot": ("--hot-weight", "tumour dose above --hot-level x P"),
    "normal": ("--normal-weight", "normal-tissue dose above --normal-level x P, by volume"),
    "mucosa": ("--mucosa-weight", "mucosa (implant surface) dose above --mucosa-level x P"),
    "organ": ("--organ-weight", "organ dose above its D2cc limit (with --soft-organs)"),
    "time": ("--time-weight", "total dwell time in units of T_ref"),
    "modulation": ("--modulation", "dwell-time modulation restriction, 0 (none) to 1"),
    "hot_level": ("--hot-level", "the tumours' hot-spot level, x P"),
    "normal_level": ("--normal-level", "the normal tissue's level, x P"),
    "mucosa_level": ("--mucosa-level", "the mucosa's level, x P"),
}

#: The flag of every parameter of :class:`ribbonplan.evaluation.dose.DoseOptions` that an
#: error may name.
FLAGS = flags_of(
    "source",
    "prescription",
    "air_kerma",
    "step",
    "tip_offset",
    "min_dwell_time",
    "calibration_date",
    "treatment_date",
    "min_v100",
    "soft_organs",
    "allow_missed_limits",
) | {f"weights.{name}": flag for name, (flag, _) in WEIGHT_OPTIONS.items()}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--out`` and the options of the README's ``dose`` table."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    _source_arguments(parser)
    _weight_arguments(parser)
    parser.add_argument(
        "--soft-organs",
        action="store_true",
        help="organ D2cc limits as penalties (--organ-weight) instead of constraints",
    )
    parser.add_argument(
        "--min-v100",
        type=number,
        default=DEFAULT_MIN_V100,
        metavar="F",
        help=f"least V100 (fraction) the organ limits may leave (default {DEFAULT_MIN_V100:g})",
    )
    parser.add_argument(
        "--allow-missed-limits",
        action="store_true",
        help="write the plan even when the organ limits leave V100 below --min-v100",
    )
    parser.add_argument(
        "--robustness",
        action="store_true",
        help="also report V100, D90 and D2cc with the dwells, the implant and S_K shifted",
    )
    parser.add_argument(
        "--nrrd",
        action="store_true",
        help="also write DIR/dose.nrrd, the dose on the coverage grid over the implant's box",
    )
    parser.add_argument("--json", action="store_true", help="print dose.json instead of tables")


def _source_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--source",
        default=DEFAULT_SOURCE,
        metavar="ID",
        help=f"TG-43 source id (default {DEFAULT_SOURCE})",
    )
    parser.add_argument(
        "--prescription",
        type=number,
        default=DEFAULT_PRESCRIPTION,
        metavar="GY",
        help=f"prescribed tumour dose in Gy (default {DEFAULT_PRESCRIPTION:g})",
    )
    parser.add_argument(
        "--air-kerma",
        type=number,
        default=DEFAULT_AIR_KERMA,
        metavar="U",
        help="air-kerma strength S_K in U on the treatment day, or on --calibration-date "
        f"(default {DEFAULT_AIR_KERMA:g})",
    )
    parser.add_argument("--calibration-date", metavar="DATE", help="day --air-kerma was measured")
    parser.add_argument(
        "--treatment-date",
        metavar="DATE",
        help="day of treatment, S_K decayed to it (default: today, with --calibration-date)",
    )
    parser.add_argument(
        "--step",
        type=number,
        default=2.5,
        metavar="MM",
        help=f"distance between dwell positions: {', '.join(f'{s:g}' for s in STEPS)} mm "
        "(default 2.5)",
    )
    parser.add_argument(
        "--tip-offset",
        type=number,
        metavar="MM",
        help="channel end to first dwell position in mm (default: half the source capsule "
        "plus a 1 mm end plug)",
    )
    parser.add_argument(
        "--min-dwell-time",
        type=number,
        default=DEFAULT_MIN_DWELL_TIME,
        metavar="S",
        help=f"least dwell time in s (default {DEFAULT_MIN_DWELL_TIME:g})",
    )


def _weight_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = Weights()
    for name, (flag, meaning) in WEIGHT_OPTIONS.items():
        parser.add_argument(
            flag,
            type=number,
            default=getattr(defaults, name),
            metavar="W",
            help=f"LP: {meaning} (default {getattr(defaults, name):g})",
        )


def options_of(args: argparse.Namespace) -> DoseOptions:
    """The :class:`DoseOptions` of the command line."""
    weights = Weights(
        **{
            name: getattr(args, flag[2:].replace("-", "_"))
            for name, (flag, _) in WEIGHT_OPTIONS.items()
        }
    )
    return DoseOptions(
        source=args.source,
        prescription=args.prescription,
        air_kerma=args.air_kerma,
        step=args.step,
        tip_offset=args.tip_offset,
        min_dwell_time=args.min_dwell_time,
        calibration_date=args.calibration_date,
        treatment_date=args.treatment_date,
        weights=weights,
        soft_organs=args.soft_organs,
        min_v100=args.min_v100,
        robustness=args.robustness,
    )


def run(args: argparse.Namespace) -> int:
    """Plan the dose, refuse missed limits, write the folder and print the report."""
    from ribbonplan.evaluation.dose import check_options
    from ribbonplan.pipeline import export_dose

    options = options_of(args)
    check_options(options)
    problem = load_problem(args)
    check_output(args, problem, args.out, folder=True, writes=OUTPUT_NAMES)
    plan = load_plan(args, problem)
    with naming_file(problem.source):
        result = export_dose(
            problem,
            plan,
            args.out,
            options=options,
            allow_missed_limits=args.allow_missed_limits,
            nrrd=args.nrrd,
        )
    warn_if_missed(result, FLAGS)
    document = result.to_dict()
    if args.json:
        print(json.dumps(document, indent=1))
    else:
        console = stdout_console()
        for item in report_tables(document):
            console.print(item, highlight=False)
    return EXIT_OK
