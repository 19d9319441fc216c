"""Tumour coverage by the dwell points of a plan (``FORMATS.md``; paper Sec. VII-B).

Dwell points (:func:`ribbonplan.geometry.ribbon.dwell_points`): each channel's dwell segment
of length L is cut into ``m = max(1, round(L / 5))`` equal cells and its dwell points are the
cell centres; with ``dwell_length`` 0 each channel has one dwell point, at its start. Tumour
points: the grid ``spacing * (i, j, k)`` points inside a
tumour. Coverage at radius eps: the fraction of tumour points with a dwell point of a solved
ribbon within eps. Lengths are millimetres.

Tumour points are found without testing every grid point of a tumour's bounding box: each z
column of the grid is filled between pairs of its crossings with the tumour's mesh, found by
exact 2D orientation tests, and only the few points within a few micrometres of the surface
(where a float32 ray test and the exact geometry may disagree) go through trimesh's ray test.
The result is the set the brute-force ``mesh.contains`` test on every grid point gives
(``tests/test_coverage.py`` keeps that test as the reference), in a small fraction of its
time: ``python -m benchmarks.coverage --reference`` times both on ``implant-fig8`` (the figures
are in README.md, Benchmarks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ribbonplan.geometry.inside import GridBox, run_points, tumour_runs
from ribbonplan.geometry.ribbon import dwell_points
from ribbonplan.limits import check_work
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED


def plan_dwell_points(problem: Problem, plan: Plan) -> np.ndarray:
    """(M, 3) dwell points of every solved ribbon of ``plan`` (mm)."""
    solved = {ribbon.name for ribbon in plan.ribbons if ribbon.status == SOLVED}
    parts = [dwell_points(spec) for spec in problem.ribbons if spec.name in solved]
    return np.vstack(parts) if parts else np.zeros((0, 3))


def tumour_points(problem: Problem, runs: list[np.ndarray] | None = None) -> np.ndarray:
    """(N, 3) grid points ``spacing * (i, j, k)`` (mm) inside any tumour, without duplicates,
    sorted lexicographically (as ``np.unique(..., axis=0)`` sorts); spacing
    ``problem.coverage_grid``.

    Each tumour's mesh is filled column by column along z by exact ray parity; the few points
    within :data:`~ribbonplan.geometry.inside.NEAR_SURFACE` of its surface are classified by
    trimesh's ray test (:func:`~ribbonplan.geometry.inside.ray_contains`) instead, so the set
    is that of testing every grid point of the tumour's bounding box with ``mesh.contains``
    (see :func:`~ribbonplan.geometry.inside.tumour_runs`). Points exactly on
    a surface count as outside, as they do for ``mesh.contains`` (except where it decides them
    at random, see :func:`ribbonplan.geometry.inside.ray_contains`). ``runs``: the tumours'
    runs when the caller has them (:func:`tumour_grid_runs`).
    """
    runs = tumour_grid_runs(problem) if runs is None else runs
    if not runs:
        return np.zeros((0, 3))
    return run_points(np.vstack(runs)) * problem.coverage_grid


def tumour_grid_runs(problem: Problem) -> list[np.ndarray]:
    """Each tumour's (R, 4) runs of coverage-grid points inside it
    (:func:`~ribbonplan.geometry.inside.tumour_runs`), within the work limit on grid points.
    """
    spacing = problem.coverage_grid
    boxes = sum(GridBox.around(t.mesh.bounds, spacing).size for t in problem.tumors)
    check_work(
        "grid_points",
        boxes,
        "coverage.grid",
        f"grid points in the tumours' bounding boxes at {spacing:g} mm",
        "a coarser coverage.grid",
    )
    return [tumour_runs(tumour.mesh, spacing) for tumour in problem.tumors]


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
