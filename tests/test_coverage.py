"""Coverage: dwell points, tumour points and covered fractions on hand-computable cases; the
fast tumour grid against the brute-force grid test it replaced."""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from skimage.measure import marching_cubes

from ribbonplan.evaluation.coverage import coverage, dwell_points, tumour_points
from ribbonplan.geometry import inside
from ribbonplan.geometry.inside import (
    GridBox,
    _exact_orientation,
    column_crossings,
    grid_points_inside,
    ray_contains,
)
from ribbonplan.geometry.shapes import (
    ShapeGeometry,
    from_manifold,
    shape_mesh,
    to_manifold,
)
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.problem import Problem
from ribbonplan.schema import Coverage, Shape
from ribbonplan.testing import brute_force_tumour_points, plan_of, steps_to_entry


def with_tumours(problem: Problem, meshes: list[trimesh.Trimesh], grid: float) -> Problem:
    """``problem`` with these tumour meshes and tumour-grid spacing ``grid`` (mm)."""
    scenario = problem.scenario.model_copy(update={"coverage": Coverage(grid=grid)})
    tumours = tuple(ShapeGeometry(f"tumors[{i}]", m, ()) for i, m in enumerate(meshes))
    return replace(problem, scenario=scenario, tumors=tumours)


def mesh_of(**shape) -> trimesh.Trimesh:
    """The mesh of one scenario shape given as keyword, e.g. ``mesh_of(sphere={...})``."""
    return shape_mesh(Shape.model_validate(shape), "tumour", Path.cwd())


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    data = yaml.safe_load(resolve_scenario_path("multi-ribbon").read_text())
    data["ribbons"] = [data["ribbons"][1]]  # x = 0, start z = 80, 3 channels along y, dwell 10
    data["tumors"] = [{"box": {"center": [0.5, 0.5, 70.5], "size": [1.5, 1.5, 1.5]}}]
    path = tmp_path_factory.mktemp("coverage") / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_scenario(path)


def test_dwell_points_are_cell_centres(problem):
    points = dwell_points(problem.ribbons[0])
    # 10 mm cut into 2 cells: centres 7.5 and 2.5 mm behind the start (behind is +z here).
    expected = [[0, y, z] for y in (-2.5, 0.0, 2.5) for z in (87.5, 82.5)]
    np.testing.assert_allclose(points, expected, atol=1e-12)


def test_zero_dwell_length_gives_the_start(problem):
    points = dwell_points(replace(problem.ribbons[0], dwell_length=0.0))
    np.testing.assert_allclose(points[:, 2], 80.0)
    assert len(points) == 3


def test_tumour_grid_points(problem):
    points = tumour_points(problem)
    expected = [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (70, 71)]
    np.testing.assert_allclose(points, expected)


def test_sphere_tumour_point_count():
    problem = load_scenario("implant-fig8")
    points = tumour_points(problem)
    assert len(points) == pytest.approx(3 * 4 / 3 * math.pi * 7**3, rel=0.02)  # three 7 mm spheres


def test_implant_fig8_tumour_points_match_brute_force():
    problem = load_scenario("implant-fig8")
    np.testing.assert_array_equal(tumour_points(problem), brute_force_tumour_points(problem))


def _cavity() -> trimesh.Trimesh:
    outer = to_manifold(mesh_of(box={"center": [0, 0, 0], "size": [6, 6, 6]}))
    inner = to_manifold(mesh_of(sphere={"center": [0.5, 0, 0], "radius": 2}))
    return from_manifold(outer - inner)


def _unmerged_box() -> trimesh.Trimesh:
    """A box whose triangles share no vertex indices (its edges are not matched by index)."""
    box = mesh_of(box={"center": [1, 1, 1], "size": [2, 2, 2]})
    corners = box.triangles.reshape(-1, 3)
    return trimesh.Trimesh(corners, np.arange(len(corners)).reshape(-1, 3), process=False)


QUARTER_TURN = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
TILTED = [[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]]
TUMOUR_CASES = {
    # Faces, edges and corners on grid points: the brute force counts them as outside.
    "box on the grid": ([{"box": {"center": [1, 1, 1], "size": [2, 2, 2]}}], 1.0),
    "box on the grid, fine": ([{"box": {"center": [1, 1, 1], "size": [2, 2, 2]}}], 0.2),
    "box, quarter turn": (
        [{"box": {"center": [0, 0, 0], "size": [4, 2, 6], "rotation": QUARTER_TURN}}],
        0.5,
    ),
    "box, tilted": (
        [{"box": {"center": [0.5, 0, 1], "size": [4, 3, 5], "rotation": TILTED}}],
        0.25,
    ),
    "overlapping boxes": (
        [
            {"box": {"center": [0, 0, 0], "size": [4, 4, 4]}},
            {"box": {"center": [2, 2, 2], "size": [4, 4, 4]}},
        ],
        1.0,
    ),
    "cylinder along z, caps on the grid": (
        [{"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 3, "height": 4}}],
        0.5,
    ),
    "cylinder along x": (
        [{"cylinder": {"center": [0, 0, 0], "axis": [1, 0, 0], "radius": 3, "height": 4}}],
        0.5,
    ),
    "cylinder, oblique": (
        [{"cylinder": {"center": [0.2, 0, 0], "axis": [1, 2, 3], "radius": 2, "height": 5}}],
        0.25,
    ),
    # Icosphere vertices and edges on grid lines (x = 0, y = 0 planes).
    "sphere at a grid point": ([{"sphere": {"center": [0, 0, 0], "radius": 4}}], 0.25),
    "spheres overlapping": (
        [
            {"sphere": {"center": [0, 0, 0], "radius": 3}},
            {"sphere": {"center": [2, 0.5, 0], "radius": 3}},
        ],
        0.25,
    ),
    "union": (
        [
            {
                "union": [
                    {"sphere": {"center": [0, 0, 0], "radius": 3}},
                    {"box": {"center": [2, 0, 0], "size": [4, 2, 2]}},
                ]
            }
        ],
        0.5,
    ),
}


#: How close (mm) a grid point must lie to a tumour's surface for ``mesh.contains`` to decide
#: it by convention: it retries rays that graze edges along other, partly random, directions,
#: so on-surface points (128 of the tilted box's, the union's edges) may come out either way
#: from run to run; the fast function decides them by :func:`ray_contains`, the same way
#: every time.
ON_SURFACE = 1e-9


def assert_equal_off_the_surface(fast: np.ndarray, brute: np.ndarray, problem: Problem) -> None:
    """``fast`` and ``brute`` (grid points, mm) hold the same points but for points on a
    tumour's surface (within :data:`ON_SURFACE`)."""
    differ = np.array(sorted({tuple(p) for p in fast} ^ {tuple(p) for p in brute}))
    if len(differ):
        distance = np.min(
            [np.abs(trimesh.proximity.signed_distance(t.mesh, differ)) for t in problem.tumors],
            axis=0,
        )
        assert np.all(distance < ON_SURFACE), differ[distance >= ON_SURFACE]


@pytest.mark.parametrize("case", sorted(TUMOUR_CASES))
def test_tumour_points_match_brute_force(problem, case):
    shapes, grid = TUMOUR_CASES[case]
    check = with_tumours(problem, [mesh_of(**shape) for shape in shapes], grid)
    fast = tumour_points(check)
    assert len(fast) > 0
    np.testing.assert_array_equal(fast, brute_force_tumour_points(check, ray_contains))
    np.testing.assert_array_equal(tumour_points(check), fast)
    assert_equal_off_the_surface(fast, brute_force_tumour_points(check), check)


@pytest.mark.parametrize("make", [_cavity, _unmerged_box], ids=["cavity", "unmerged"])
def test_tumour_points_of_odd_meshes_match_brute_force(problem, make):
    check = with_tumours(problem, [make()], 0.5)
    np.testing.assert_array_equal(tumour_points(check), brute_force_tumour_points(check))


def test_columns_crossing_an_open_mesh_an_odd_number_of_times_use_the_ray_test(problem):
    box = mesh_of(box={"center": [2, 2, 2], "size": [4, 4, 4]})
    top = np.flatnonzero(box.triangles_center[:, 2] == 4)
    opened = trimesh.Trimesh(box.vertices, np.delete(box.faces, top[0], axis=0), process=False)
    grid = GridBox.around(opened.bounds, 1.0)
    assert np.all(grid.low == 0)  # local grid indices are global ones here
    column, _, odd = column_crossings(opened, grid)
    # Open columns: one crossing (the bottom), under the removed half of the top face.
    assert len(odd) > 0 and not np.isin(odd, column).any()
    points = {tuple(p) for p in tumour_points(with_tumours(problem, [opened], 1.0))}
    for flat in odd:
        i, j = divmod(int(flat), int(grid.shape[1]))
        line = np.array([[i, j, k] for k in range(int(grid.shape[2]))], dtype=float)
        expected = {tuple(p) for p in line[ray_contains(opened, line)]}
        assert {p for p in points if p[:2] == (i, j)} == expected


def test_tumour_points_hand_counted(problem):
    # A 2 x 2 x 2 box on the grid: 27 points in its closure, of which only the centre is
    # strictly inside (points on the surface count as outside, as the ray test says).
    box = mesh_of(box={"center": [1, 1, 1], "size": [2, 2, 2]})
    np.testing.assert_array_equal(tumour_points(with_tumours(problem, [box], 1.0)), [[1, 1, 1]])
    # At 0.5 mm the open box holds 3 x 3 x 3 points; a copy shifted by 0.5 mm adds its x = 2
    # layer of 3 x 3 (its x = 0.5 face lies inside the first box, its x = 1 ... 1.5 are shared).
    shifted = mesh_of(box={"center": [1.5, 1, 1], "size": [2, 2, 2]})
    points = tumour_points(with_tumours(problem, [box, shifted], 0.5))
    assert len(points) == 27 + 9
    assert len(np.unique(points, axis=0)) == len(points)
    assert np.all(np.diff(points @ [1e6, 1e3, 1]) > 0)  # lexicographic order
    assert tumour_points(with_tumours(problem, [], 1.0)).shape == (0, 3)


def test_hand_computed_coverage(problem):
    plan = plan_of(problem, [steps_to_entry(problem, problem.ribbons[0])])
    result = coverage(problem, plan)
    assert result.tumour_points == 8 and result.dwell_points == 6
    # The farthest tumour point (1, 1, 70) is nearest to (0, 0, 82.5).
    assert result.eps_100 == pytest.approx(math.sqrt(1 + 1 + 12.5**2))
    # The z = 71 layer lies within 11.6 mm, the z = 70 layer beyond 12.
    np.testing.assert_allclose(result.fraction([11.4, 12.0, 13.0]), [0.0, 0.5, 1.0])


def test_single_dwell_point_by_hand(problem):
    # One channel with no dwell segment: its only dwell point is the start (0, 0, 80).
    spec = replace(problem.ribbons[0], channels=1, width=problem.ribbons[0].pitch, dwell_length=0)
    single = replace(problem, ribbons=(spec,))
    plan = plan_of(single, [steps_to_entry(single, spec)])
    result = coverage(single, plan)
    assert result.tumour_points == 8 and result.dwell_points == 1
    # Squared distances from (0, 0, 80): 81, 82, 82, 83 for the z = 71 layer, then
    # 100, 101, 101, 102 for z = 70.
    np.testing.assert_allclose(result.nearest, np.sqrt([100, 81, 101, 82, 101, 82, 102, 83]))
    fractions = result.fraction([8.9, 9.01, 9.06, 9.2, 10.01, 10.06, 10.1])
    np.testing.assert_allclose(fractions, np.array([0, 1, 3, 4, 5, 7, 8]) / 8)
    assert result.eps_100 == pytest.approx(math.sqrt(102))


def test_failed_ribbons_cover_nothing(problem):
    plan = plan_of(problem, [steps_to_entry(problem, problem.ribbons[0])])
    failed = replace(plan, ribbons=(replace(plan.ribbons[0], status="failed"),))
    result = coverage(problem, failed)
    assert result.dwell_points == 0 and np.all(result.fraction([100.0]) == 0)


def test_cli_coverage_json(problem, tmp_path, capsys):
    import json

    from ribbonplan.cli import main
    from ribbonplan.io.plan import write_plan

    plan_path = write_plan(
        plan_of(problem, [steps_to_entry(problem, problem.ribbons[0])]), tmp_path / "plan.json"
    )
    assert (
        main(["coverage", str(problem.source), str(plan_path), "--eps", "12", "13", "--json"]) == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert result["tumour_points"] == 8 and result["dwell_points"] == 6
    assert [c["fraction"] for c in result["coverage"]] == [0.5, 1.0]
    assert result["eps_100"] == pytest.approx(math.sqrt(158.25))
    assert main(["coverage", str(problem.source), str(plan_path), "--eps", "-1"]) == 1


def _exact_sign(origin: np.ndarray, end: np.ndarray, at: np.ndarray) -> float:
    """Sign of ``cross(end - origin, at - origin)`` for float (2,) points, in fractions."""
    ox, oy, ex, ey, ax, ay = (Fraction(float(v)) for v in (*origin, *end, *at))
    value = (ex - ox) * (ay - oy) - (ey - oy) * (ax - ox)
    return float((value > 0) - (value < 0))


def test_exact_orientation_matches_fractions_on_close_calls():
    rng = np.random.default_rng(7)
    count = 3000
    origin = rng.normal(size=(count, 2)) * 10.0 ** rng.integers(-300, 300, size=(count, 1))
    direction = rng.normal(size=(count, 2)) * 10.0 ** rng.integers(-5, 5, size=(count, 1))
    end = origin + direction
    at = origin + rng.normal(size=(count, 1)) * direction  # on the line but for rounding
    quarter = slice(0, count, 4)  # grid-like: exact in float64, many exact ties
    origin[quarter], end[quarter] = (
        np.round(origin[quarter] * 8) / 8,
        np.round(end[quarter] * 8) / 8,
    )
    at[quarter] = (origin[quarter] + end[quarter]) / 2
    at[1::9] = 5e-324 * rng.integers(-3, 4, size=(len(at[1::9]), 2))  # subnormal points
    expected = [_exact_sign(*row) for row in zip(origin, end, at, strict=True)]
    with np.errstate(over="ignore", invalid="ignore"):
        sides = _exact_orientation(origin, end, at)
    np.testing.assert_array_equal(sides, expected)
    assert {-1.0, 0.0, 1.0} <= set(expected)


def _voxel_surface() -> trimesh.Trimesh:
    """The marching-cubes surface of a voxelised sphere and box (0.25 mm pixels, 1 mm slices,
    as an imported CT structure): its vertices and many of its edges lie on the points and
    lines of a 0.5 mm grid, so the orientation tests meet exact ties and close calls."""
    step = np.array([0.25, 0.25, 1.0])
    origin = np.array([-3.125, -3.125, -3.5])  # vertices at multiples of 0.25, 0.25, 1 mm
    axes = [origin[a] + step[a] * np.arange(n) for a, n in enumerate((26, 26, 8))]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    solid = (x**2 + y**2 + z**2 <= 2.6**2) | ((x > 0.5) & (y > -1) & (y < 2) & (z < 1.5))
    field = np.pad(np.where(solid, 1.0, -1.0), 1, constant_values=-1.0)
    vertices, faces, _, _ = marching_cubes(field, level=0.0, allow_degenerate=False)
    return trimesh.Trimesh(origin + (vertices - 1.0) * step, faces, process=True)


@pytest.mark.parametrize("spacing", [0.5, 1.0])
def test_points_inside_a_voxel_surface_match_the_ray_test(spacing, monkeypatch):
    mesh = _voxel_surface()
    assert mesh.is_watertight
    close_calls = []
    exact = inside._exact_orientation
    monkeypatch.setattr(
        inside, "_exact_orientation", lambda *rows: close_calls.append(len(rows[0])) or exact(*rows)
    )
    fast = grid_points_inside(mesh, spacing)
    assert sum(close_calls) > 100
    box = GridBox.around(mesh.bounds, spacing)
    grid = box.points(np.arange(int(box.size)))
    np.testing.assert_array_equal(fast, grid[ray_contains(mesh, grid)])
    assert len(fast) > 0
