"""The dose folder ``ribbonplan dose`` writes, all or nothing, and the tables it prints.

- ``dwells.json``: the dwell plan (``ribbonplan/dwell-1``);
- ``dose.json``: the clinic's report (:meth:`ribbonplan.evaluation.dose.DoseResult.to_dict`);
- ``dvh.png``: the cumulative DVH of each tumour and organ at risk (matplotlib, Agg);
- ``view.html``: the viewer with the isodose surfaces at 100 % and 150 % of P;
- ``dose.nrrd`` (when asked): the dose on the coverage grid over the implant's box.

Units: mm, s, Gy, U, cm^3.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ribbonplan.dose.dwells import DwellPlan, write_dwell_plan
from ribbonplan.dose.grid import plan_dose_grid, write_nrrd
from ribbonplan.dose.statistics import cumulative_dvh
from ribbonplan.io.files import staged_directory
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem

#: A structure's dose for the DVH: its name and (N,) doses (Gy) at its points (equal volumes).
Sample = tuple[str, np.ndarray]

#: Every entry the dose folder may hold.
OUTPUT_NAMES = ("dwells.json", "dose.json", "dvh.png", "view.html", "dose.nrrd")

#: The DVH's axes in its figure (fractions of its width and height): where matplotlib's
#: ``tight_layout`` puts them for the DVH's labels at its size, fixed so that it is drawn once.
DVH_MARGINS = {"left": 0.103, "right": 0.979, "bottom": 0.13, "top": 0.92}
#: Where the DVH's legend goes: the corner the cumulative curves leave empty (high dose, high
#: volume), where matplotlib's search for the ``"best"`` place puts it, fixed.
DVH_LEGEND = "upper right"
#: zlib's level for ``dvh.png``: the fastest (PNG is lossless: the same pixels, a larger file).
DVH_COMPRESSION = 1


def write_dose_folder(
    problem: Problem,
    plan: Plan,
    dwells: DwellPlan,
    document: dict[str, Any],
    dvh: tuple[Sequence[Sample], Sequence[Sample]],
    out_dir: Path | str,
    nrrd: bool = False,
) -> list[Path]:
    """Write the folder of the module docstring into ``out_dir`` (staged: all or nothing):
    ``dwells``, ``document`` as ``dose.json``, the DVH of ``dvh`` (the tumours' and the
    organs' samples, :func:`write_dvh`); the paths written."""
    from ribbonplan.exporters.view import ISODOSE_SPACING, IsodoseView, write_html

    grid = plan_dose_grid(problem, dwells, ISODOSE_SPACING)
    names = ["dwells.json", "dose.json", "dvh.png", "view.html"] + (["dose.nrrd"] if nrrd else [])
    with staged_directory(Path(out_dir), owned=OUTPUT_NAMES) as staging:
        write_dwell_plan(dwells, staging / "dwells.json")
        text = json.dumps(document, indent=1)
        (staging / "dose.json").write_text(text + "\n", encoding="utf-8")
        write_dvh(
            *dvh, dwells.prescription, f"Cumulative DVH, {dwells.scenario}", staging / "dvh.png"
        )
        write_html(
            problem, plan, staging / "view.html", isodose=IsodoseView(grid, dwells.prescription)
        )
        if nrrd:
            same = grid.spacing == problem.coverage_grid
            write_nrrd(staging / "dose.nrrd", grid if same else plan_dose_grid(problem, dwells))
    return [Path(out_dir) / name for name in names]


def write_dvh(
    tumours: Sequence[Sample],
    organs: Sequence[Sample],
    prescription: float,
    title: str,
    path: Path,
) -> None:
    """The cumulative DVH (volume receiving at least a dose, %, against the dose, Gy) of
    every tumour (solid), all tumours together (black) and every organ at risk (dashed), as
    a PNG at ``path`` (matplotlib's Agg canvas, no pyplot; drawn once, in the margins
    :data:`DVH_MARGINS`, the legend at :data:`DVH_LEGEND` and the title just above the axes,
    where matplotlib would put it with no tick labels on top: nothing is placed by
    searching)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    every = np.concatenate([dose for _, dose in tumours]) if tumours else np.zeros(0)
    top = max(3.0 * prescription, float(np.max(every, initial=0.0)))
    bins = np.linspace(0.0, top, 400)
    figure = Figure(figsize=(7, 4.5), dpi=120)
    FigureCanvasAgg(figure)
    figure.subplots_adjust(**DVH_MARGINS)
    axes = figure.subplots()
    for name, dose in tumours:
        axes.plot(bins, 100 * cumulative_dvh(dose, bins), label=name)
    axes.plot(bins, 100 * cumulative_dvh(every, bins), "k", lw=2, label="all tumours")
    for name, dose in organs:
        axes.plot(bins, 100 * cumulative_dvh(dose, bins), "--", label=name)
    axes.axvline(
        prescription, color="grey", ls=":", lw=1, label=f"prescription {prescription:g} Gy"
    )
    axes.set_xlabel("dose (Gy)")
    axes.set_ylabel("volume receiving at least (%)")
    axes.set_xlim(0, top)
    axes.set_ylim(0, 101)
    axes.grid(alpha=0.3)
    axes.legend(fontsize="small", loc=DVH_LEGEND)
    axes.set_title(title, y=1.0)
    figure.savefig(path, format="png", pil_kwargs={"compress_level": DVH_COMPRESSION})


def report_tables(document: dict[str, Any]) -> list[Any]:
    """What ``ribbonplan dose`` prints of ``dose.json``'s ``document``: a line on the source
    and loading, the tumour and organ tables, lines on normal tissue, mucosa and indices,
    and the robustness table when there is one (rich renderables)."""
    from rich.table import Table

    loading = document["loading"]
    strength = f"S_K {document['air_kerma_strength']:.6g} U on {document['treatment_date']}"
    if document["calibration"] is not None:
        calibration = document["calibration"]
        strength += f" ({calibration['air_kerma_strength']:.6g} U on {calibration['date']})"
    lines: list[Any] = [
        f"{document['source']}, {strength}, prescription {document['prescription']:g} Gy: "
        f"total time {document['total_time']:.1f} s, TRAK {document['TRAK']:.0f} uGy m^2; "
        f"{loading['dwells_loaded']} of {loading['dwells']} dwells and "
        f"{loading['channels_loaded']} of {loading['channels']} channels loaded, longest "
        f"dwell {loading['longest_dwell']:.1f} s ({_cell(loading['longest_dwell_share'], '{:.0%}')}"
        f" of the time)"
    ]
    tumours = Table(title="Tumour dose")
    for column in (
        "tumour",
        "cm^3",
        "V100",
        "V100 cm^3",
        "V150",
        "V200",
        "D90 Gy",
        "D98 Gy",
        "mean Gy",
    ):
        tumours.add_column(column)
    stats = document["statistics"]
    for entry in [*stats["tumours"], {"name": "all", **stats["all"]}]:
        tumours.add_row(
            entry["name"],
            _cell(entry["volume_cc"], "{:.2f}"),
            _cell(entry["V100"], "{:.1%}"),
            _cell(entry["V100_cc"], "{:.2f}"),
            _cell(entry["V150"], "{:.1%}"),
            _cell(entry["V200"], "{:.1%}"),
            *(_cell(entry[d], "{:.2f}") for d in ("D90", "D98", "mean")),
        )
    lines.append(tumours)
    if document["organs"]:
        lines.append(_organ_table(document["organs"]))
    lines.extend(_tissue_lines(document))
    if "robustness" in document:
        lines.append(_robustness_table(document["robustness"]))
    return lines


def _organ_table(organs: list[dict[str, Any]]) -> Any:
    from rich.table import Table

    table = Table(title="Organs at risk")
    for column in ("organ", "cm^3", "D0.1cc Gy", "D1cc Gy", "D2cc Gy", "Dmax Gy", "limit Gy"):
        table.add_column(column)
    table.add_column("D2cc within")
    for organ in organs:
        verdict = {True: "yes", False: "NO", None: "-"}[organ["within_limit"]]
        table.add_row(
            organ["name"],
            _cell(organ["volume_cc"], "{:.1f}"),
            *(_cell(organ[d], "{:.2f}") for d in ("D0.1cc", "D1cc", "D2cc", "Dmax")),
            _cell(organ["limit_D2cc"], "{:g}"),
            verdict,
        )
    return table


def _tissue_lines(document: dict[str, Any]) -> list[str]:
    normal, mucosa, indices = document["normal_tissue"], document["mucosa"], document["indices"]
    unloaded = document["loading"]["unloaded_channels"]
    lines = [
        f"normal tissue: {normal['V100_cc']:.1f} cm^3 at >= 100 % of the prescription, "
        f"{normal['V150_cc']:.1f} cm^3 at >= 150 %; COIN {_cell(indices['COIN'], '{:.3f}')}, "
        f"DHI {_cell(indices['DHI'], '{:.3f}')}",
        f"mucosa (implant surface, {mucosa['area_cm2']:.1f} cm^2): Dmax "
        f"{_cell(mucosa['Dmax'], '{:.1f}')} Gy, {_cell(mucosa['V150'], '{:.1%}')} of its area at "
        f">= 150 %, {_cell(mucosa['V200'], '{:.1%}')} at >= 200 %",
    ]
    if unloaded:
        numbers = ", ".join(str(c["number"]) for c in unloaded)
        lines.append(f"channels with no dwell time: {numbers}")
    return lines


def _robustness_table(rows: list[dict[str, Any]]) -> Any:
    from rich.table import Table

    table = Table(title="Robustness")
    organs = list(rows[0]["D2cc"]) if rows else []
    for column in ("case", "V100", "D90 Gy", *(f"{name} D2cc Gy" for name in organs)):
        table.add_column(column)
    for row in rows:
        table.add_row(
            row["case"],
            _cell(row["V100"], "{:.1%}"),
            _cell(row["D90"], "{:.2f}"),
            *(_cell(row["D2cc"][name], "{:.2f}") for name in organs),
        )
    return table


def _cell(value: float | None, pattern: str) -> str:
    """``value`` formatted by ``pattern``, ``-`` for None."""
    return "-" if value is None else pattern.format(value)
