"""Tumour coverage by the dwell points of a plan (``FORMATS.md``; paper Sec. VII-B).

Dwell points: each channel's dwell segment of length L is cut into ``m = max(1, round(L / 5))``
equal cells and its dwell points are the cell centres; with ``dwell_length`` 0 each channel has
one dwell point, at its start. Tumour points: the grid ``spacing * (i, j, k)`` points inside a
tumour. Coverage at radius eps: the fraction of tumour points with a dwell point of a solved
ribbon within eps. Lengths are millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ribbonplan.plan import SOLVED, Plan
from ribbonplan.problem import Problem, RibbonSpec

#: Length of one source, the spacing the dwell segment is cut at (mm).
SOURCE_LENGTH = 5.0


def dwell_points(ribbon: RibbonSpec) -> np.ndarray:
    """(channels * m, 3) dwell points of one ribbon (mm), channel by channel, tip first."""
    cells = max(1, round(ribbon.dwell_length / SOURCE_LENGTH))
    tangent, binormal, start = ribbon.start[:3, 0], ribbon.start[:3, 2], ribbon.start[:3, 3]
    along = -ribbon.dwell_length + (np.arange(cells) + 0.5) * ribbon.dwell_length / cells
    offsets = ribbon.channel_offsets()
    points = start + along[None, :, None] * tangent + offsets[:, None, None] * binormal
    return points.reshape(-1, 3)


def plan_dwell_points(problem: Problem, plan: Plan) -> np.ndarray:
    """(M, 3) dwell points of every solved ribbon of ``plan`` (mm)."""
    solved = {ribbon.name for ribbon in plan.ribbons if ribbon.status == SOLVED}
    parts = [dwell_points(spec) for spec in problem.ribbons if spec.name in solved]
    return np.vstack(parts) if parts else np.zeros((0, 3))


def tumour_points(problem: Problem) -> np.ndarray:
    """(N, 3) grid points (spacing ``problem.coverage_grid`` mm) inside any tumour."""
    spacing = problem.coverage_grid
    found = []
    for tumour in problem.tumors:
        low = np.ceil(tumour.mesh.bounds[0] / spacing)
        high = np.floor(tumour.mesh.bounds[1] / spacing)
        axes = [np.arange(a, b + 1) * spacing for a, b in zip(low, high, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        found.append(grid[tumour.mesh.contains(grid)])
    if not found:
        return np.zeros((0, 3))
    return np.unique(np.vstack(found), axis=0)


@dataclass(frozen=True)
class Coverage:
    """Nearest-dwell-point distances of the tumour points, and what follows from them.

    Attributes:
        nearest: (N,) distance (mm) from each tumour point to its nearest dwell point
            (inf when the plan has no dwell point).
        dwell_points: number of dwell points M.
    """

    nearest: np.ndarray
    dwell_points: int

    @property
    def tumour_points(self) -> int:
        """Number of tumour points N."""
        return len(self.nearest)

    def fraction(self, eps: np.ndarray | float) -> np.ndarray:
        """Covered fraction at each radius ``eps`` (mm); 1 when there are no tumour points."""
        eps = np.atleast_1d(np.asarray(eps, dtype=float))
        if self.tumour_points == 0:
            return np.ones_like(eps)
        ordered = np.sort(self.nearest)
        return np.searchsorted(ordered, eps, side="right") / self.tumour_points

    @property
    def eps_100(self) -> float:
        """The least radius (mm) at which every tumour point is covered."""
        return float(self.nearest.max()) if self.tumour_points else 0.0


def coverage(problem: Problem, plan: Plan) -> Coverage:
    """Distances from every tumour point to the dwell points of the plan's solved ribbons."""
    targets = tumour_points(problem)
    sources = plan_dwell_points(problem, plan)
    if len(sources) == 0:
        return Coverage(np.full(len(targets), np.inf), 0)
    nearest, _ = cKDTree(sources).query(targets, workers=-1)
    return Coverage(np.asarray(nearest, dtype=float), len(sources))
