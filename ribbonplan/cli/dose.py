"""``ribbonplan dose SCENARIO PLAN --out DIR``: optimized dwell times and the tumour dose.

The dose itself is :func:`ribbonplan.evaluation.dose.plan_dose`; this command writes, all or
nothing, ``DIR/dwells.json`` (``ribbonplan/dwell-1``), ``DIR/dose.json`` (statistics, total
time, solver status, source, prescription, air-kerma strength), ``DIR/dvh.png`` and, with
``--nrrd``, ``DIR/dose.nrrd``, and ``DIR/view.html``, the viewer with the isodose surfaces at
100 % and 150 % of the prescription. Units: mm, s, Gy, U.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ribbonplan.dose.dwells import (
    DEFAULT_AIR_KERMA,
    DEFAULT_PRESCRIPTION,
    DEFAULT_SOURCE,
    DEFAULT_STEP,
    write_dwell_plan,
)
from ribbonplan.dose.grid import plan_dose_grid, write_nrrd
from ribbonplan.dose.optimize import Weights
from ribbonplan.dose.statistics import cumulative_dvh
from ribbonplan.evaluation.dose import (
    DoseResult,
    check_options,
    dose_document,
    plan_dose,
)
from ribbonplan.exporters.view import ISODOSE_SPACING, IsodoseView, write_html
from ribbonplan.io.files import staged_directory

from .common import (
    EXIT_OK,
    check_output,
    load_plan,
    load_problem,
    naming_file,
    scenario_arguments,
)

#: Every entry ``dose`` may write into its folder.
OUTPUT_NAMES = ("dwells.json", "dose.json", "dvh.png", "view.html", "dose.nrrd")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, PLAN, ``--out``, ``--source``, ``--prescription``, ``--air-kerma``,
    ``--step``, ``--modulation``, ``--nrrd`` and ``--json``."""
    scenario_arguments(parser, plan_file=True)
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    parser.add_argument(
        "--source", default=DEFAULT_SOURCE, metavar="ID",
        help=f"TG-43 source id (default {DEFAULT_SOURCE})",
    )  # fmt: skip
    parser.add_argument(
        "--prescription", type=float, default=DEFAULT_PRESCRIPTION, metavar="GY",
        help=f"prescribed tumour dose in Gy (default {DEFAULT_PRESCRIPTION:g})",
    )  # fmt: skip
    parser.add_argument(
        "--air-kerma", type=float, default=DEFAULT_AIR_KERMA, metavar="U",
        help=f"air-kerma strength S_K in U (default {DEFAULT_AIR_KERMA:g})",
    )  # fmt: skip
    parser.add_argument(
        "--step", type=float, default=DEFAULT_STEP, metavar="MM",
        help=f"distance between candidate dwell positions in mm (default {DEFAULT_STEP:g})",
    )  # fmt: skip
    parser.add_argument(
        "--modulation", type=float, default=Weights().modulation, metavar="W",
        help="weight of the time differences between neighbouring dwells of a channel in the "
        "LP (a dwell-time modulation restriction; 0.001 spreads the times evenly along "
        "each loaded channel of the demo plan; default "
        f"{Weights().modulation:g}: none)",
    )  # fmt: skip
    parser.add_argument(
        "--nrrd", action="store_true",
        help="also write DIR/dose.nrrd, the dose on the coverage grid over the implant's box",
    )  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print dose.json instead of a table")


def write_dvh(result: DoseResult, path: Path) -> None:
    """The cumulative DVH (fraction of tumour points vs dose, Gy) per tumour and for all of
    them, as a PNG at ``path`` (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prescription = result.dwells.prescription
    top = max(3.0 * prescription, float(np.max(result.dose, initial=0.0)))
    bins = np.linspace(0.0, top, 400)
    figure, axes = plt.subplots(figsize=(7, 4.5), dpi=120)
    for k, entry in enumerate(result.statistics["tumours"]):
        axes.plot(
            bins, 100 * cumulative_dvh(result.dose[result.labels == k], bins), label=entry["name"]
        )
    axes.plot(bins, 100 * cumulative_dvh(result.dose, bins), "k", lw=2, label="all tumours")
    axes.axvline(
        prescription, color="grey", ls="--", lw=1, label=f"prescription {prescription:g} Gy"
    )
    axes.set_xlabel("dose (Gy)")
    axes.set_ylabel("tumour volume receiving at least (%)")
    axes.set_xlim(0, top)
    axes.set_ylim(0, 101)
    axes.grid(alpha=0.3)
    axes.legend()
    axes.set_title(f"Cumulative DVH, {result.dwells.scenario}")
    figure.tight_layout()
    figure.savefig(path, format="png")
    plt.close(figure)


def run(args: argparse.Namespace) -> int:
    """Plan the dose, write the outputs (all or nothing) and print the summary."""
    check_options(args.source, args.prescription, args.air_kerma, args.step, args.modulation)
    problem = load_problem(args)
    check_output(args, problem, args.out, folder=True, writes=OUTPUT_NAMES)
    plan = load_plan(args, problem)
    with naming_file(problem.source):
        result = plan_dose(
            problem, plan, args.source, args.prescription, args.air_kerma, args.step,
            Weights(modulation=args.modulation),
        )  # fmt: skip
        grid = plan_dose_grid(problem, result.dwells, ISODOSE_SPACING)
    document = dose_document(result)
    with staged_directory(args.out) as staging:
        write_dwell_plan(result.dwells, staging / "dwells.json")
        (staging / "dose.json").write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
        write_dvh(result, staging / "dvh.png")
        isodose = IsodoseView(grid, result.dwells.prescription)
        write_html(problem, plan, staging / "view.html", isodose=isodose)
        if args.nrrd:
            same = grid.spacing == problem.coverage_grid
            write_nrrd(
                staging / "dose.nrrd", grid if same else plan_dose_grid(problem, result.dwells)
            )
    if args.json:
        print(json.dumps(document, indent=1))
    else:
        _print_table(document)
    return EXIT_OK


def _print_table(document: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    optimizer = document["optimizer"]
    console.print(
        f"{document['source']}, S_K {document['air_kerma_strength']:g} U, prescription "
        f"{document['prescription']:g} Gy: {document['active_dwells']} of {document['dwells']} "
        f"dwells, total time {document['total_time']:.1f} s; LP status {optimizer['status']} "
        f"({optimizer['message']})",
        highlight=False,
    )
    table = Table(title="Tumour dose")
    for column in ("tumour", "points", "V100", "V150", "V200", "D90 Gy", "D98 Gy", "mean Gy"):
        table.add_column(column)
    stats = document["statistics"]
    for entry in [*stats["tumours"], {"name": "all", **stats["all"]}]:
        volumes = [_cell(entry[v], "{:.1%}") for v in ("V100", "V150", "V200")]
        doses = [_cell(entry[d], "{:.2f}") for d in ("D90", "D98", "mean")]
        table.add_row(entry["name"], str(entry["points"]), *volumes, *doses)
    console.print(table)
    for organ in document["organs"]:
        verdict = ""
        if organ["within_limit"] is not None:
            word = "within" if organ["within_limit"] else "ABOVE"
            verdict = f" ({word} the limit {organ['limit_D2cc']:g} Gy)"
        d2cc_text, max_text = _cell(organ["D2cc"], "{:.2f}"), _cell(organ["max"], "{:.2f}")
        console.print(
            f"organ {organ['name']}: {organ['volume_cc']:.1f} cm^3, D2cc {d2cc_text} Gy"
            f"{verdict}, max {max_text} Gy",
            highlight=False,
        )


def _cell(value: float | None, pattern: str) -> str:
    """``value`` formatted by ``pattern``, ``-`` for None (a tumour without points)."""
    return "-" if value is None else pattern.format(value)
