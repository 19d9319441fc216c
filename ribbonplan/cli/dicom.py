"""``ribbonplan dicom SCENARIO PLAN --out DIR``: verify, then write the DICOM-RT study.

The study (:mod:`ribbonplan.exporters.dicom`): a synthetic CT of the printed implant, the RT
Structure Set, the RT Plan (Brachy) and, with ``--dwells``, the dwell times of ``ribbonplan
dose`` and the RT Dose; written all or nothing. Units: mm, s, Gy, U, HU.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from ribbonplan.dose.dwells import (
    DEFAULT_AIR_KERMA,
    DEFAULT_SOURCE,
    read_dwell_plan,
)
from ribbonplan.dose.grid import dose_grid_axes
from ribbonplan.errors import InputError
from ribbonplan.exporters.dicom import (
    DEFAULT_MACHINE,
    DEFAULT_MATERIAL_HU,
    DEFAULT_VOXEL,
    DicomOptions,
    output_names,
)
from ribbonplan.exporters.dicom.common import PHANTOM, PHANTOM_NAME
from ribbonplan.pipeline import InvalidPlanError, export_dicom

from .common import (
    EXIT_INVALID_PLAN,
    EXIT_NOT_SOLVED,
    EXIT_OK,
    check_output,
    flags_of,
    integer,
    load_plan,
    load_problem,
    naming_plan,
    number,
    scenario_arguments,
    stdout_console,
)
from .report import print_report

log = logging.getLogger("ribbonplan")


#: The options of the library parameters its errors may name.
FLAGS = flags_of(
    "dwells",
    "voxel",
    "material_hu",
    "source_date",
    "machine",
    "patient_id",
    "patient_name",
    "lumen",
    "transfer_tube",
    "source",
    "air_kerma",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--out``, ``--dwells`` and the study's options."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    parser.add_argument(
        "--dwells",
        type=Path,
        metavar="DWELLS.json",
        help="dwells.json of `ribbonplan dose` for this scenario and plan: dwell times in the "
        "RT Plan and the RT Dose",
    )
    _study_arguments(parser)
    _delivery_arguments(parser)


def _study_arguments(parser: argparse.ArgumentParser) -> None:
    """The patient, the synthetic CT and the channels' ROIs."""
    parser.add_argument(
        "--patient-id", default=PHANTOM, metavar="ID", help=f"Patient ID (default {PHANTOM!r})"
    )
    parser.add_argument(
        "--patient-name",
        default=PHANTOM_NAME,
        metavar="N",
        help=f"Patient's Name, DICOM PN as family^given (default {PHANTOM_NAME!r})",
    )
    parser.add_argument(
        "--voxel",
        type=number,
        default=DEFAULT_VOXEL,
        metavar="MM",
        help=f"voxel size of the synthetic CT in mm (default {DEFAULT_VOXEL:g})",
    )
    parser.add_argument(
        "--material-hu",
        type=integer,
        default=DEFAULT_MATERIAL_HU,
        metavar="HU",
        help=f"CT number of the printing material in HU (default {DEFAULT_MATERIAL_HU})",
    )
    parser.add_argument(
        "--lumen",
        type=number,
        metavar="MM",
        help="lumen diameter in mm of the channel ROIs and the CT's air (default: the "
        "scenario's printing block, else 1.75)",
    )


def _delivery_arguments(parser: argparse.ArgumentParser) -> None:
    """The afterloader, its transfer tube and the source of a plan without dwell times."""
    parser.add_argument(
        "--transfer-tube",
        type=number,
        default=0.0,
        metavar="MM",
        help="transfer tube length in mm, from the afterloader to the entry face, added to the "
        "channels' inner and effective lengths (default 0: not given)",
    )
    parser.add_argument(
        "--source",
        metavar="ID",
        help=f"source model of the plan without --dwells (default {DEFAULT_SOURCE}; with "
        "--dwells the file's)",
    )
    parser.add_argument(
        "--air-kerma",
        type=number,
        metavar="U",
        help=f"air-kerma strength S_K in U without --dwells (default {DEFAULT_AIR_KERMA:g}; "
        "with --dwells the file's)",
    )
    parser.add_argument(
        "--source-date",
        metavar="DATE",
        help="the day --air-kerma holds, without --dwells (default today; with --dwells the "
        "file's calibration or treatment day)",
    )
    parser.add_argument(
        "--machine",
        default=DEFAULT_MACHINE,
        metavar="NAME",
        help=f"Treatment Machine Name, the afterloader (default {DEFAULT_MACHINE!r})",
    )


def run(args: argparse.Namespace) -> int:
    """Verify the plan and write the study; exit 3 (nothing written) when the plan breaks a
    rule, 4 when some ribbons are unsolved (the solved ones are written)."""
    problem = load_problem(args)
    writes = output_names(dose=args.dwells is not None)
    check_output(args, problem, args.out, folder=True, writes=writes)
    plan = load_plan(args, problem, ribbons=False)
    dwells = None
    if args.dwells is not None:
        dwells = read_dwell_plan(args.dwells)
        dose_grid_axes(problem, dwells, dwells_field="dwells")  # the RT Dose's work, at once
        for option in ("source", "air_kerma", "source_date"):
            if getattr(args, option) is not None:
                raise InputError(
                    f"--{option.replace('_', '-')}", "comes from the --dwells file; omit it"
                )
    options = DicomOptions(
        patient_id=args.patient_id,
        patient_name=args.patient_name,
        voxel=args.voxel,
        material_hu=args.material_hu,
        transfer_tube=args.transfer_tube,
        lumen=args.lumen,
        source=args.source or DEFAULT_SOURCE,
        air_kerma=DEFAULT_AIR_KERMA if args.air_kerma is None else args.air_kerma,
        source_date=args.source_date,
        machine=args.machine,
    )
    console = stdout_console()
    try:
        with naming_plan(args):
            report = export_dicom(problem, plan, args.out, dwells=dwells, options=options)
    except InvalidPlanError as error:
        print_report(error.report, console)
        console.print("nothing written: the plan breaks the rules above", markup=False)
        return EXIT_INVALID_PLAN
    nx, ny, nz = report.ct_shape
    console.print(
        f"wrote {len(report.files)} files ({report.bytes / 1e6:.1f} MB) to {report.out_dir} in "
        f"{report.seconds:.1f} s: CT {nx} x {ny} x {nz} voxels of {options.voxel:g} mm "
        f"({nz} slices in ct/), rtstruct.dcm ({report.rois} ROIs, {report.contours} contours), "
        f"rtplan.dcm ({report.channels} channels, {report.control_points} control points)"
        + (", rtdose.dcm" if report.dose else ""),
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    for name in report.skipped:
        log.warning("ribbon %s is not solved and was not written", name)
    return EXIT_NOT_SOLVED if report.skipped else EXIT_OK
