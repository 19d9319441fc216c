"""The clinic's report of a dwell plan's dose (``dose.json``'s statistics), as a physicist
reads it (GEC-ESTRO, ICRU 89), computed from the dwell plan alone:

- per tumour and for all: V100, V150, V200 (fraction and cm^3), D90, D98, mean, max (Gy);
  COIN (Baltas's conformal index) and DHI ((V100 - V150) / V100);
- per organ at risk: D0.1cc, D1cc, D2cc, Dmax, mean (Gy), volume, its D2cc limit and whether
  D2cc is within it;
- normal tissue (everything outside the implant and the tumours): the volume receiving at
  least 100 % and 150 % of P (cm^3), over all the tissue the dose can reach (below);
- the mucosa (the implant's surface outside the entry region): Dmax and the shares of its
  area at >= 150 % and >= 200 % of P;
- TRAK, the total reference air kerma ``S_K * total time`` (uGy m^2, U h), and the loading:
  dwells and channels with time of those printed, the longest dwell and its share of the
  total time, and the channels with no time.

**Normal tissue over all of it.** Its grid (:data:`NORMAL_GRID` mm) is measured in cells of
:data:`CELL_POINTS` points a side; a cell is skipped when an upper bound on the dose anywhere
in it (:meth:`ribbonplan.dose.kernel.DwellKernel.dose_bound`) is below 100 % of P, so every
point that receives the prescription is counted. Units: mm, s, Gy, U, cm^3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ribbonplan.channels import Channel
from ribbonplan.dose.dwells import DwellPlan
from ribbonplan.dose.kernel import SECONDS_PER_HOUR, DwellKernel, gy_per_second, rate_bound
from ribbonplan.dose.statistics import (
    ORGAN_VOLUMES,
    conformity,
    dose_of_hottest,
    dose_statistics,
    homogeneity,
)
from ribbonplan.limits import check_work
from ribbonplan.problem import Problem

from .structures import OrganPoints, Structures, tissue_mask

#: Spacing (mm) of the grid that measures the normal tissue.
NORMAL_GRID = 2.0
#: Points per side of the cells whose dose bound decides whether they are measured.
CELL_POINTS = 4
#: The normal tissue's and the mucosa's reported levels, multiples of P.
TISSUE_LEVELS = (1.0, 1.5)
MUCOSA_LEVELS = (1.5, 2.0)


@dataclass(frozen=True, eq=False)
class StructureDoses:
    """The dose of a dwell plan at the points of the structures it is reported on.

    Attributes:
        tumour: (N,) dose (Gy) at the tumour points.
        organs: per organ at risk, (n,) dose (Gy) at its report points (``points``).
        mucosa: (K,) dose (Gy) at the mucosa's points.
    """

    tumour: np.ndarray
    organs: tuple[np.ndarray, ...]
    mucosa: np.ndarray


def structure_doses(found: Structures, dwells: DwellPlan) -> StructureDoses:
    """The dose of ``dwells`` at every structure's points of ``found``, each evaluated once."""
    kernel, times = dwells.kernel(), dwells.times
    return StructureDoses(
        tumour=kernel.dose(found.tumour_points, times),
        organs=tuple(kernel.dose(organ.points, times) for organ in found.organs),
        mucosa=kernel.dose(found.mucosa, times),
    )


def dose_report(
    problem: Problem,
    found: Structures,
    dwells: DwellPlan,
    channels: Sequence[Channel],
    doses: StructureDoses | None = None,
) -> dict[str, Any]:
    """The report of the module docstring for the dwell plan ``dwells`` of ``problem``
    (``doses``: its :func:`structure_doses`, when the caller has them)."""
    doses = structure_doses(found, dwells) if doses is None else doses
    kernel, times = dwells.kernel(), dwells.times
    p = dwells.prescription
    statistics = dose_statistics(
        doses.tumour, p, found.tumour_labels, found.tumour_names, found.spacing**3
    )
    normal = normal_tissue(problem, kernel, times, p)
    overall = statistics["all"]
    covered = overall["V100_cc"] if overall["points"] else 0.0
    return {
        "statistics": statistics,
        "indices": {
            "COIN": conformity(covered, overall["volume_cc"], covered + normal["V100_cc"]),
            "DHI": homogeneity(overall["V100"], overall["V150"]) if overall["points"] else None,
        },
        "organs": [
            organ_report(organ, dose)
            for organ, dose in zip(found.organs, doses.organs, strict=True)
        ],
        "normal_tissue": normal,
        "mucosa": mucosa_report(found, doses.mucosa, p),
        "TRAK": dwells.air_kerma_strength * dwells.total_time / SECONDS_PER_HOUR,
        "loading": loading(dwells, channels),
    }


def organ_report(organ: OrganPoints, dose: np.ndarray) -> dict[str, Any]:
    """One organ's volume, D0.1cc, D1cc, D2cc, Dmax and mean (Gy, None below the volume),
    its D2cc limit and whether D2cc is within it (None without a limit or a D2cc), from
    ``dose`` (n,), the dose (Gy) at its points."""
    cell = organ.spacing**3
    found: dict[str, Any] = {
        "name": organ.organ.name,
        "points": len(dose),
        "volume_cc": organ.volume / 1000.0,
    }
    for name, volume in ORGAN_VOLUMES:
        found[name] = dose_of_hottest(dose, cell, volume)
    found["Dmax"] = float(dose.max()) if len(dose) else math.nan
    found["mean"] = float(dose.mean()) if len(dose) else math.nan
    limit = organ.organ.d2cc
    found["limit_D2cc"] = limit
    value = found["D2cc"]
    found["within_limit"] = None if limit is None or math.isnan(value) else bool(value <= limit)
    return found


def mucosa_report(found: Structures, dose: np.ndarray, prescription: float) -> dict[str, Any]:
    """The mucosa's area (cm^2), points, Dmax (Gy) and shares of its area at each of
    :data:`MUCOSA_LEVELS` x P (``V150``, ``V200``)."""
    report: dict[str, Any] = {
        "area_cm2": found.mucosa_area / 100.0,
        "points": len(dose),
        "Dmax": float(dose.max()) if len(dose) else math.nan,
    }
    for level in MUCOSA_LEVELS:
        share = float(np.mean(dose >= level * prescription)) if len(dose) else math.nan
        report[f"V{round(100 * level)}"] = share
    return report


def loading(dwells: DwellPlan, channels: Sequence[Channel]) -> dict[str, Any]:
    """Dwells and channels with time of those printed, the longest dwell (s) and its share of
    the total time, and the channels with no time (number, ribbon, channel index)."""
    times = dwells.times
    loaded = {(d.ribbon, d.channel) for d in dwells.dwells if d.time > 0}
    total = float(times.sum())
    return {
        "dwells": len(times),
        "dwells_loaded": int(np.count_nonzero(times > 0)),
        "channels": len(channels),
        "channels_loaded": sum((c.ribbon, c.index) in loaded for c in channels),
        "longest_dwell": float(times.max()) if len(times) else 0.0,
        "longest_dwell_share": float(times.max()) / total if total > 0 else None,
        "unloaded_channels": [
            {"number": c.number, "ribbon": c.ribbon, "channel": c.index}
            for c in channels
            if (c.ribbon, c.index) not in loaded
        ],
    }


def normal_tissue(
    problem: Problem, kernel: DwellKernel, times: np.ndarray, prescription: float
) -> dict[str, Any]:
    """The normal tissue's volumes (cm^3) at each of :data:`TISSUE_LEVELS` x P (``V100_cc``,
    ``V150_cc``) on the :data:`NORMAL_GRID` grid, every point that can reach P measured
    (those of the cells that may reach it whose own dose bound reaches it)."""
    level = min(TISSUE_LEVELS) * prescription
    points = reachable_points(problem, kernel, times, level, NORMAL_GRID)
    points = points[kernel.dose_bound(points, 0.0, times) >= level]
    dose = kernel.dose(points, times)
    cell = NORMAL_GRID**3 / 1000.0
    report: dict[str, Any] = {"grid": NORMAL_GRID}
    for multiple in TISSUE_LEVELS:
        count = int(np.count_nonzero(dose >= multiple * prescription))
        report[f"V{round(100 * multiple)}_cc"] = count * cell
    return report


def reachable_points(
    problem: Problem, kernel: DwellKernel, times: np.ndarray, level: float, spacing: float
) -> np.ndarray:
    """(n, 3) grid points ``spacing * (i, j, k)`` (mm) outside the implant and the tumours
    where the dose of ``times`` may reach ``level`` Gy: those of the cells of
    :data:`CELL_POINTS` points a side whose dose bound reaches it (no other point can)."""
    loaded = np.flatnonzero(times > 0)
    if len(loaded) == 0:
        return np.zeros((0, 3))
    reach = _reach(kernel, float(times[loaded].sum()), level)
    positions = kernel.positions[loaded]
    size = spacing * CELL_POINTS
    low = np.floor((positions.min(axis=0) - reach) / size).astype(np.int64) * CELL_POINTS
    high = np.ceil((positions.max(axis=0) + reach) / size).astype(np.int64) * CELL_POINTS
    shape = tuple(int(v) for v in high - low)
    check_work(
        "grid_points",
        float(np.prod(shape)),
        "prescription",
        f"points of the normal tissue's grid at {spacing:g} mm",
        "a lower air_kerma or dose",
    )
    cells = np.argwhere(np.ones(tuple(n // CELL_POINTS for n in shape), dtype=bool))
    centres = (low + (cells + 0.5) * CELL_POINTS - 0.5) * spacing
    radius = math.sqrt(3.0) * (CELL_POINTS - 1) * spacing / 2.0
    kept = cells[kernel.dose_bound(centres, radius, times) >= level]
    offsets = np.argwhere(np.ones((CELL_POINTS,) * 3, dtype=bool))
    index = (kept[:, None, :] * CELL_POINTS + offsets[None]).reshape(-1, 3)
    index = index[tissue_mask(problem, spacing, low, shape)[tuple(index.T)]]
    return (index + low) * spacing


def _reach(kernel: DwellKernel, total_time: float, level: float) -> float:
    """A distance (mm) beyond which ``total_time`` s of dwells give less than ``level`` Gy
    (the least one on a fine scale of distances where :func:`rate_bound` says so)."""
    distances = np.geomspace(1.0, 1e4, 400)
    per_second = gy_per_second(rate_bound(kernel.source, distances), kernel.air_kerma)
    below = np.flatnonzero(per_second * total_time < level)
    return float(distances[below[0]]) if len(below) else float(distances[-1])
