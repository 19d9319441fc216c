"""``ribbonplan import DICOM_DIR --out DIR --implant ROI ...``: a clinic's CT series and RT
Structure Set as a scenario for ``ribbonplan design`` (:mod:`ribbonplan.io.dicom_import`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ribbonplan import checks
from ribbonplan.errors import InputError
from ribbonplan.io.dicom_import import Request, import_study, scenario_file_name

from .common import EXIT_OK, check_output, flags_of, stdout_console

#: The options of the library parameters its errors may name.
FLAGS = flags_of("entry", "implant", "tumours", "organs", "obstacles", "name")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """DICOM_DIR, ``--out`` and the ROIs to import."""
    parser.add_argument(
        "dicom_dir",
        metavar="DICOM_DIR",
        type=Path,
        help="folder of one CT series and its RT Structure Set",
    )
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    parser.add_argument(
        "--implant",
        required=True,
        metavar="ROI",
        help="the applicator's ROI (or the cavity's), the implant",
    )
    parser.add_argument(
        "--tumour",
        action="append",
        default=[],
        metavar="ROI",
        help="a target ROI (HR-CTV); repeat for several",
    )
    parser.add_argument(
        "--organ",
        action="append",
        default=[],
        metavar="ROI[:D2CC_GY]",
        help="an organ at risk, with its D2cc limit in Gy; repeat",
    )
    parser.add_argument(
        "--obstacle",
        action="append",
        default=[],
        metavar="ROI",
        help="a region the channels must avoid; repeat",
    )
    parser.add_argument(
        "--entry",
        default="auto",
        metavar="auto|disk:CX,CY,CZ,NX,NY,NZ,R",
        help="the entry region: auto (the largest disk on the implant's largest "
        "flat face) or a disk in mm (default auto)",
    )
    parser.add_argument(
        "--name",
        metavar="NAME",
        help="the scenario's name (default: the folder's); its file is NAME.yaml, characters "
        "other than letters, digits, '.', '_' and '-' as '_'",
    )


def organ(text: str) -> tuple[str, float | None]:
    """``ROI`` or ``ROI:D2CC_GY`` as (name, limit)."""
    name, _, limit = text.rpartition(":") if ":" in text else (text, "", "")
    if not limit:
        return text, None
    return name, checks.positive(limit, f"--organ {text}", "Gy")


def run(args: argparse.Namespace) -> int:
    """Import the study and write the scenario."""
    request = Request(
        implant=args.implant,
        tumours=tuple(args.tumour),
        organs=tuple(organ(text) for text in args.organ),
        obstacles=tuple(args.obstacle),
        entry=args.entry,
    )
    name = args.name if args.name is not None else args.dicom_dir.resolve().name or "imported"
    source, out = args.dicom_dir.resolve(), args.out.resolve()
    if out == source or source in out.parents:
        raise InputError("--out", f"{args.out} is inside DICOM_DIR; write elsewhere")
    check_output(args, None, args.out, folder=True, writes=[scenario_file_name(name)])
    written = import_study(args.dicom_dir, args.out, request, name)
    stdout_console().print(f"wrote {written} and its meshes", highlight=False)
    return EXIT_OK
