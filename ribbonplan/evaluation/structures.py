"""The points at which the dose is optimised and reported, one set per structure.

- **Tumours**: the coverage grid's points inside each tumour
  (:func:`ribbonplan.evaluation.coverage.tumour_points`), labelled by tumour.
- **Organs at risk**: the centres of the coverage grid's cells inside each organ's shape, so
  that a face lying on a grid plane loses no layer of cells (D2cc within 1 % of a fine grid);
  the LP takes the cells of a grid of :data:`ORGAN_LP_GRID` mm, the report those of the
  coverage grid.
- **Mucosa**: the implant's outer surface outside the entry region, the tissue the implant
  touches: points spread evenly over it (about one per :data:`MUCOSA_AREA` mm^2, trimesh's
  ``sample_surface_even`` with a fixed seed), each standing for an equal share of its area.
- **Normal tissue** (everything outside the implant and the tumours): in the LP, the grid
  points :data:`FALLOFF_GRID` mm apart within :data:`FALLOFF_MARGIN` mm of a tumour (the
  dose's fall-off region); the report measures it over all the tissue the dose can reach
  (:mod:`ribbonplan.evaluation.dose_report`).

Units: mm, mm^2, mm^3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ribbonplan.geometry.inside import (
    grid_box_size,
    grid_points_inside,
    inside_mask,
    mark_inside,
    run_points,
)
from ribbonplan.geometry.shapes import shape_mesh
from ribbonplan.limits import check_work
from ribbonplan.problem import Problem
from ribbonplan.schema import Organ

from .coverage import tumour_grid_runs, tumour_points

#: Spacing (mm) of the organ cells the LP's hard limits hold.
ORGAN_LP_GRID = 2.0
#: Area (mm^2) of the mucosa each of its points stands for.
MUCOSA_AREA = 3.0
#: Seed of the mucosa's points (the same points on every run).
MUCOSA_SEED = 0
#: Spacing (mm) of the normal-tissue points of the LP.
FALLOFF_GRID = 3.0
#: Distance (mm) from the tumours within which normal tissue is in the LP.
FALLOFF_MARGIN = 20.0
#: Distance (mm) within which a mucosa point counts as lying on the entry region.
ON_ENTRY = 1e-6


@dataclass(frozen=True, eq=False)
class OrganPoints:
    """One organ at risk and its points.

    Attributes:
        organ: the scenario's organ (name, shape, ``d2cc`` limit in Gy or None).
        points: (n, 3) its cell centres on the coverage grid (mm), for the report.
        spacing: the coverage grid's spacing (mm); each point stands for ``spacing^3``.
        lp_points: (k, 3) its cell centres on the :data:`ORGAN_LP_GRID` grid (mm).
    """

    organ: Organ
    points: np.ndarray
    spacing: float
    lp_points: np.ndarray

    @property
    def volume(self) -> float:
        """The organ's volume as its cells count it (mm^3)."""
        return len(self.points) * self.spacing**3


@dataclass(frozen=True, eq=False)
class Structures:
    """Every structure's points (see the module docstring).

    Attributes:
        tumour_points: (N, 3) tumour points (mm) on the coverage grid.
        tumour_labels: (N,) the tumour (0-based) each lies in.
        tumour_names: each tumour's label, e.g. ``tumors[0]``.
        spacing: the coverage grid's spacing (mm).
        organs: the organs at risk, in the scenario's order.
        mucosa: (K, 3) points on the implant's surface outside the entry region (mm).
        mucosa_area: that surface's area (mm^2).
        mucosa_normals: (K, 3) the surface's outward unit normals at the mucosa's points.
        falloff: (F, 3) normal-tissue points of the LP (mm).
    """

    tumour_points: np.ndarray
    tumour_labels: np.ndarray
    tumour_names: list[str]
    spacing: float
    organs: list[OrganPoints]
    mucosa: np.ndarray
    mucosa_area: float
    mucosa_normals: np.ndarray
    falloff: np.ndarray

    @property
    def tumour_volume(self) -> float:
        """The tumours' volume as their points count it (mm^3)."""
        return len(self.tumour_points) * self.spacing**3


def structures(problem: Problem) -> Structures:
    """The points of every structure of ``problem`` (see the module docstring); the organs'
    grids are checked against the work limits first, as the tumours' are."""
    meshes = organ_meshes(problem)
    runs = tumour_grid_runs(problem)
    points = tumour_points(problem, runs)
    mucosa, area, normals = mucosa_points(problem)
    return Structures(
        tumour_points=points,
        tumour_labels=tumour_labels(problem, points, runs),
        tumour_names=[tumour.label for tumour in problem.tumors],
        spacing=problem.coverage_grid,
        organs=organ_points(problem, meshes),
        mucosa=mucosa,
        mucosa_area=area,
        mucosa_normals=normals,
        falloff=falloff_points(problem, points),
    )


def tumour_labels(
    problem: Problem, points: np.ndarray, runs: list[np.ndarray] | None = None
) -> np.ndarray:
    """(N,) index (0-based, in the scenario's order) of the first tumour of ``problem`` whose
    grid points (its runs, :func:`~.coverage.tumour_grid_runs`, the test behind the tumour
    points; ``runs`` when the caller has them) hold each of ``points`` (N, 3) (mm, on the
    coverage grid); -1 for a point in none."""
    spacing = problem.coverage_grid
    runs = tumour_grid_runs(problem) if runs is None else runs
    index = np.rint(np.asarray(points, dtype=float).reshape(-1, 3) / spacing).astype(np.int64)
    labels = np.full(len(index), -1, dtype=int)
    for k, tumour_runs in enumerate(runs):
        inside = _members(index, run_points(tumour_runs))
        labels[(labels < 0) & inside] = k
    return labels


def _members(index: np.ndarray, of: np.ndarray) -> np.ndarray:
    """(N,) whether each integer row of ``index`` (N, 3) is a row of ``of`` (n, 3)."""
    if len(of) == 0 or len(index) == 0:
        return np.zeros(len(index), dtype=bool)
    of = np.asarray(of, dtype=np.int64)
    low = np.minimum(index.min(axis=0), of.min(axis=0))
    size = np.maximum(index.max(axis=0), of.max(axis=0)) - low + 1
    keys = np.ravel_multi_index(tuple((of - low).T), tuple(size))
    return np.isin(np.ravel_multi_index(tuple((index - low).T), tuple(size)), keys)


def organ_meshes(problem: Problem) -> list[trimesh.Trimesh]:
    """Each organ at risk's mesh, in the scenario's order, once the grid points of their
    bounding boxes at the coverage grid, all organs together, are within the ``grid_points``
    work limit (the first organ past it is named)."""
    base_dir = problem.source.parent if problem.source is not None else Path.cwd()
    spacing = problem.coverage_grid
    meshes: list[trimesh.Trimesh] = []
    total = 0.0
    for i, organ in enumerate(problem.scenario.organs):
        mesh = shape_mesh(organ.shape, f"organs[{i}] ({organ.name})", base_dir)
        total += grid_box_size(mesh, spacing)
        boxes = "the organ's bounding box" if i == 0 else f"the boxes of organs[0] to [{i}]"
        check_work(
            "grid_points",
            total,
            f"organs[{i}] ({organ.name})",
            f"grid points in {boxes} at {spacing:g} mm",
            "fewer or smaller organs or a coarser coverage.grid",
        )
        meshes.append(mesh)
    return meshes


def organ_points(
    problem: Problem, meshes: list[trimesh.Trimesh] | None = None
) -> list[OrganPoints]:
    """Each organ at risk of the scenario with its cell centres (mm) on the coverage grid
    and on the LP's grid; ``meshes``: their :func:`organ_meshes` (default: found here, the
    cells counted against the ``grid_points`` work limit)."""
    spacing = problem.coverage_grid
    meshes = organ_meshes(problem) if meshes is None else meshes
    found = []
    for organ, mesh in zip(problem.scenario.organs, meshes, strict=True):
        fine = grid_points_inside(mesh, spacing, offset=0.5)
        coarse = grid_points_inside(mesh, max(ORGAN_LP_GRID, spacing), offset=0.5)
        found.append(OrganPoints(organ, fine, spacing, coarse))
    return found


def mucosa_points(problem: Problem) -> tuple[np.ndarray, float, np.ndarray]:
    """(K, 3) points (mm) spread evenly over the implant's surface outside the entry region,
    that surface's area (mm^2), and (K, 3) the surface's outward unit normal at each point."""
    mesh = problem.implant.mesh
    entry = problem.entry
    centres = mesh.triangles_center
    on_entry = (np.abs(entry.plane_offset(centres)) <= ON_ENTRY) & (
        entry.inside_margin(centres) >= -ON_ENTRY
    )
    area = float(mesh.area_faces[~on_entry].sum())
    count = max(1, math.ceil(mesh.area / MUCOSA_AREA))
    points, faces = trimesh.sample.sample_surface_even(mesh, count, seed=MUCOSA_SEED)
    keep = ~(
        (np.abs(entry.plane_offset(points)) <= ON_ENTRY)
        & (entry.inside_margin(points) >= -ON_ENTRY)
    )
    normals = mesh.face_normals[faces[keep]]
    return np.asarray(points[keep], dtype=float), area, np.asarray(normals, dtype=float)


def tissue_mask(
    problem: Problem, spacing: float, low: np.ndarray, shape: tuple[int, int, int]
) -> np.ndarray:
    """(nx, ny, nz) bool: whether each grid point ``spacing * (low + (i, j, k))`` (mm; ``low``
    (3,) integer grid coordinates of the first point) is normal tissue, outside the implant
    and every tumour (:func:`~ribbonplan.geometry.inside.inside_mask`)."""
    covered = inside_mask(problem.implant.mesh, spacing, low, shape)
    for tumour in problem.tumors:
        mark_inside(covered, tumour.mesh, spacing, low)
    return ~covered


def falloff_points(problem: Problem, tumour: np.ndarray) -> np.ndarray:
    """(F, 3) grid points :data:`FALLOFF_GRID` mm apart (mm) outside the implant and the
    tumours and within :data:`FALLOFF_MARGIN` mm of a tumour point of ``tumour`` (N, 3)."""
    if len(tumour) == 0:
        return np.zeros((0, 3))
    spacing = FALLOFF_GRID
    low = np.floor((tumour.min(axis=0) - FALLOFF_MARGIN) / spacing).astype(np.int64)
    high = np.ceil((tumour.max(axis=0) + FALLOFF_MARGIN) / spacing).astype(np.int64)
    shape = tuple(int(v) for v in high - low + 1)
    check_work(
        "grid_points",
        float(np.prod(shape)),
        "coverage.grid",
        "normal-tissue points around the tumours",
        "smaller tumours",
    )
    points = (np.argwhere(tissue_mask(problem, spacing, low, shape)) + low) * spacing
    # The tree's shape changes how fast the nearest distances are found, not what they are;
    # midpoint splits of unshrunk cells were measured faster on these grid points (``python -m
    # benchmarks.dose`` times the structures' points).
    tree = cKDTree(tumour, balanced_tree=False, compact_nodes=False)
    distance, _ = tree.query(points, distance_upper_bound=FALLOFF_MARGIN)
    return points[np.isfinite(distance)]
