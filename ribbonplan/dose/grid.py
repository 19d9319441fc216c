"""The dose of a dwell plan on a grid, and the grid written as NRRD (``dose.nrrd``, pynrrd).

:func:`plan_dose_grid` evaluates a dwell plan's dose on the coverage grid over the implant's
and the tumours' bounding box (the grid ``ribbonplan dose --nrrd`` writes and the RT Dose of
``ribbonplan dicom`` carries). The grid holds the points ``origin + spacing * (i, j, k)`` (mm)
of a box; its dose (Gy, float32) is written as one NRRD file, x fastest, in the space
``right-anterior-superior`` with the scenario's coordinates unchanged (as the 3D Slicer
markups of ``export`` are), so that 3D Slicer shows it over the channels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import nrrd
import numpy as np
from numpy.typing import ArrayLike

from ribbonplan.geometry.shapes import shape_mesh
from ribbonplan.limits import check_work
from ribbonplan.problem import Problem

from .dwells import DwellPlan, dose_at


def grid_axes(bounds: ArrayLike, spacing: float, field: str = "coverage.grid") -> list[np.ndarray]:
    """The grid's coordinates (mm) along x, y, z: multiples of ``spacing`` (mm) covering the
    box ``bounds`` (2, 3) (mm). Past the ``grid_points`` work limit a
    :class:`~ribbonplan.errors.WorkLimitError` names ``field``, where the spacing comes from."""
    box = np.asarray(bounds, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):  # a tiny spacing: inf, refused below
        low = np.floor(box[0] / spacing) * spacing
        sizes = np.floor((box[1] - low) / spacing + 1e-9) + 1
        count = float(np.prod(sizes))
    check_work(
        "grid_points",
        count,
        field,
        f"points of the dose grid at {spacing:g} mm",
        f"a coarser {field}",
    )
    count = sizes.astype(int)
    return [low[a] + spacing * np.arange(count[a]) for a in range(3)]


def grid_points(axes: list[np.ndarray]) -> np.ndarray:
    """(nx * ny * nz, 3) points (mm) of the grid ``axes``, x fastest (NRRD's order)."""
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


@dataclass(frozen=True)
class DoseGrid:
    """A dose on a regular grid.

    Attributes:
        axes: the grid's coordinates (mm) along x, y and z, each ascending, ``spacing`` apart.
        spacing: the distance (mm) between neighbouring grid points on every axis.
        dose: (nx, ny, nz) dose (Gy) at the points ``(axes[0][i], axes[1][j], axes[2][k])``.
    """

    axes: list[np.ndarray]
    spacing: float
    dose: np.ndarray


def structure_bounds(problem: Problem) -> np.ndarray:
    """(2, 3) the bounding box (mm) of the implant, the tumours and the organs at risk."""
    base_dir = problem.source.parent if problem.source is not None else Path.cwd()
    boxes = [problem.implant.mesh.bounds, *(t.mesh.bounds for t in problem.tumors)]
    boxes += [
        shape_mesh(organ.shape, f"organs[{i}] ({organ.name})", base_dir).bounds
        for i, organ in enumerate(problem.scenario.organs)
    ]
    return np.array([np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)])


def dose_grid_axes(
    problem: Problem,
    dwells: DwellPlan,
    spacing: float | None = None,
    dwells_field: str | None = None,
) -> tuple[list[np.ndarray], float]:
    """The axes (mm) and the spacing (mm) of :func:`plan_dose_grid`'s grid, once its work
    is known to be within the limits: its points (``grid_points``) and its points times the
    dwells of ``dwells`` with a time (``dose_pairs``). Allocates nothing but the axes, so
    callers check the work before they start on anything else.

    Raises:
        WorkLimitError: naming ``coverage.grid`` (or ``dose grid spacing`` for a given
            ``spacing``) past either limit; past ``dose_pairs``, ``dwells_field`` instead
            when given (the parameter the dwells come from, e.g. a dwell file's).
    """
    field = "coverage.grid" if spacing is None else "dose grid spacing"
    spacing = problem.coverage_grid if spacing is None else spacing
    bounds = structure_bounds(problem) + np.array([[-spacing], [spacing]])
    axes = grid_axes(bounds, spacing, field)
    count = math.prod(len(a) for a in axes)
    active = sum(1 for d in dwells.dwells if d.time > 0)
    check_work(
        "dose_pairs",
        float(count) * active,
        dwells_field or field,
        f"point-dwell pairs of the dose grid ({count:,} points at {spacing:g} mm x {active:,} "
        "dwells with a time)",
        "fewer dwells" if dwells_field else f"a coarser {field} or fewer dwells",
    )
    return axes, spacing


def plan_dose_grid(
    problem: Problem,
    dwells: DwellPlan,
    spacing: float | None = None,
    dwells_field: str | None = None,
) -> DoseGrid:
    """The dose (Gy) of ``dwells`` (only those with a time) on the grid of ``spacing`` mm
    (default: the coverage grid, ``problem.coverage_grid``) over the bounding box of the
    implant, the tumours and the organs at risk, one grid step beyond it on every side (so
    that every contour of theirs lies inside the grid), evaluated a block of point-dwell
    pairs at a time (:meth:`~ribbonplan.dose.kernel.DwellKernel.dose`), within the work
    limits (:func:`dose_grid_axes`, which names ``dwells_field``)."""
    axes, spacing = dose_grid_axes(problem, dwells, spacing, dwells_field)
    dose = dose_at(grid_points(axes), dwells)  # the kernel evaluates the loaded dwells only
    sizes = [len(a) for a in axes]
    return DoseGrid(axes, spacing, dose.reshape(sizes[::-1]).transpose())


def write_nrrd(path: Path | str, grid: DoseGrid) -> None:
    """Write ``grid`` as a float32 NRRD at ``path`` (x fastest)."""
    header = {
        "space": "right-anterior-superior",
        "space directions": np.eye(3) * grid.spacing,
        "space origin": np.array([a[0] for a in grid.axes], dtype=float),
        "space units": ["mm", "mm", "mm"],
        "kinds": ["domain", "domain", "domain"],
        "encoding": "raw",
    }
    nrrd.write(str(path), grid.dose.astype(np.float32), header, index_order="F")
