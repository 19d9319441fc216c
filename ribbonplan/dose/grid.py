"""The dose of a dwell plan on a grid, and the grid written as NRRD (``dose.nrrd``, pynrrd).

:func:`plan_dose_grid` evaluates a dwell plan's dose on the coverage grid over the implant's
and the tumours' bounding box (the grid ``ribbonplan dose --nrrd`` writes and the RT Dose of
``ribbonplan dicom`` carries). The grid holds the points ``origin + spacing * (i, j, k)`` (mm)
of a box; its dose (Gy, float32) is written as one NRRD file, x fastest, in the space
``right-anterior-superior`` with the scenario's coordinates unchanged (as the 3D Slicer
markups of ``export`` are), so that 3D Slicer shows it over the channels.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import nrrd
import numpy as np
from numpy.typing import ArrayLike

from ribbonplan.geometry.shapes import shape_mesh
from ribbonplan.limits import check_work
from ribbonplan.problem import Problem

from .dwells import DwellPlan, dose_at

#: Point-dwell pairs per block when the dose is evaluated on a grid: the engine's temporaries,
#: a few (points, dwells) float64 matrices, stay about 1 MB each, within the processor's
#: caches (blocks of 20000 points, about 3.5 MB each with 22 dwells, were slower; the
#: commands that make the grid, ``dose`` and ``dicom``, are timed by ``python -m
#: benchmarks.commands``, see docs/results/commands.json).
BLOCK_PAIRS = 1 << 17


def grid_axes(bounds: ArrayLike, spacing: float, field: str = "coverage.grid") -> list[np.ndarray]:
    """The grid's coordinates (mm) along x, y, z: multiples of ``spacing`` (mm) covering the
    box ``bounds`` (2, 3) (mm). Past the ``grid_points`` work limit a
    :class:`~ribbonplan.errors.WorkLimitError` names ``field``, where the spacing comes from."""
    box = np.asarray(bounds, dtype=float)
    low = np.floor(box[0] / spacing) * spacing
    sizes = np.floor((box[1] - low) / spacing + 1e-9) + 1
    check_work(
        "grid_points",
        float(np.prod(sizes)),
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


def plan_dose_grid(problem: Problem, dwells: DwellPlan, spacing: float | None = None) -> DoseGrid:
    """The dose (Gy) of ``dwells`` (only those with a time) on the grid of ``spacing`` mm
    (default: the coverage grid, ``problem.coverage_grid``) over the bounding box of the
    implant, the tumours and the organs at risk, one grid step beyond it on every side (so
    that every contour of theirs lies inside the grid), evaluated :data:`BLOCK_PAIRS`
    point-dwell pairs at a time."""
    field = "coverage.grid" if spacing is None else "dose grid spacing"
    spacing = problem.coverage_grid if spacing is None else spacing
    active = DwellPlan(
        dwells.scenario,
        dwells.source,
        dwells.air_kerma_strength,
        dwells.prescription,
        tuple(d for d in dwells.dwells if d.time > 0),
    )
    bounds = structure_bounds(problem) + np.array([[-spacing], [spacing]])
    axes = grid_axes(bounds, spacing, field)
    points = grid_points(axes)
    block = max(1, BLOCK_PAIRS // max(len(active.dwells), 1))
    dose = np.concatenate(
        [dose_at(points[i : i + block], active) for i in range(0, len(points), block)]
    )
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
