"""Stage 1, the sequential RRT: its distance, draws, geometry checks and end-to-end plans.

Every end-to-end run is bounded by iterations, not time, so it is the same on any machine.
Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

import coal
import numpy as np
import pytest

from ribbonplan import status
from ribbonplan.geometry.collision import ConvexPieces
from ribbonplan.geometry.ribbon import (
    RibbonSpec,
    dwell_vertices,
    hull_error,
    piece_vertices,
    section_corner_radius,
)
from ribbonplan.geometry.solids import mesh_solid
from ribbonplan.io.plan import plan_to_json
from ribbonplan.io.scenario import builtin_scenarios, load_scenario
from ribbonplan.kinematics import (
    arc_points,
    integrate,
    pose_from_frame,
    propagate,
    step_transform,
)
from ribbonplan.planning.rrt import RRTSettings, entry_distance, plan_rrt, planning_order
from ribbonplan.planning.rrt.passages import PassageLine, find_passages
from ribbonplan.planning.rrt.sampling import (
    Footprints,
    TargetSampler,
    arc_point,
    sample_controls,
    twist_towards,
)
from ribbonplan.planning.rrt.search import Attempt, RibbonSearch
from ribbonplan.planning.rrt.steering import best_step, step_transforms
from ribbonplan.planning.rrt.tree import (
    NearestNodeSearch,
    SearchTree,
    reachability_distance,
    twist_lead,
)
from ribbonplan.planning.rrt.validity import (
    MAX_HULL_ERROR,
    PieceChecker,
    edge_subdivision,
    edge_vertices,
    entry_fraction,
    entry_ok,
    path_pieces,
)
from ribbonplan.plans import failed_ribbon
from ribbonplan.schema import Limits
from ribbonplan.status import FAILED
from ribbonplan.tolerances import RRT_MARGIN, rrt_distance
from ribbonplan.verifier import verify_plan

KAPPA = 0.1  # 1/mm: the tightest radius is 10 mm
LIMITS = Limits(
    max_step=2.0,
    max_curvature=KAPPA,
    max_torsion=0.05,
    max_total_curvature=3.0,
    max_total_torsion=2.0,
)
#: The planner's default settings (the tunings of the draws and searches below).
DEFAULTS = RRTSettings()

#: Seeds and iteration budgets of the end-to-end runs (narrow-passage: a seed that passes the
#: slot early; every seed of 0..29 passes within 20,000 iterations, see benchmarks/rrt.py).
END_TO_END = {
    "no-obstacle": (0, 2_000),
    "two-walls": (0, 20_000),
    "multi-ribbon": (0, 5_000),
    "implant-fig8": (0, 20_000),
    "implant-crowded": (0, 20_000),
    "implant-oar": (0, 20_000),
    "narrow-passage": (8, 20_000),
    "homotopy": (0, 20_000),
}


@pytest.fixture(scope="module")
def problems():
    cache = {}

    def get(name: str, channels: int | None = None):
        if (name, channels) not in cache:
            cache[name, channels] = load_scenario(name, channels=channels)
        return cache[name, channels]

    return get


def reach(point, turn_left=math.inf):
    """Reachability distance from a node at the origin heading along +x."""
    positions, tangents = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]])
    return reachability_distance(positions, tangents, np.asarray(point, float), KAPPA, turn_left)[0]


def bounded(seed: int, iterations: int, **changes) -> RRTSettings:
    """Settings bounded by iterations only (deterministic on any machine)."""
    return RRTSettings(seed=seed, max_iterations=iterations, time_limit=math.inf, **changes)


def rrt_checker(problem) -> PieceChecker:
    """The RRT's checker of ``problem`` (the RRT's distance beyond its clearance)."""
    return PieceChecker(problem, rrt_distance(problem.clearance))


def rrt_status(ribbon) -> str:
    """The RRT status of a ribbon the RRT planned."""
    return ribbon.extra["rrt"]["status"]


# ----------------------------------------------------------------------------- distance


def first_attempt(problem, settings) -> Attempt:
    """The RRT's first attempt at ``problem`` with ``settings``, nothing fixed yet."""
    return Attempt(
        problem,
        settings,
        settings.resolved_step_length(problem),
        rrt_checker(problem),
        Footprints(),
        None,
        0,
    )


def test_straight_ahead_is_the_euclidean_distance():
    assert reach([7.0, 0.0, 0.0]) == pytest.approx(7.0)
    assert reach([0.0, 0.0, 0.0]) == 0.0


def test_quarter_turn_on_the_tightest_circle():
    # The circle of radius 10 tangent to +x at the origin passes through (10, 10, 0) after a
    # quarter turn, in any plane containing the tangent.
    assert reach([10.0, 10.0, 0.0]) == pytest.approx(math.pi / 2 / KAPPA)
    assert reach([10.0, 0.0, -10.0]) == pytest.approx(math.pi / 2 / KAPPA)


def test_a_gentle_arc_is_longer_than_its_chord():
    point = np.array([20.0, 3.0, 0.0])
    radius = point @ point / (2 * 3.0)
    assert reach(point) == pytest.approx(2 * radius * math.asin(np.linalg.norm(point) / 2 / radius))


def test_points_needing_a_tighter_turn_are_unreachable():
    assert math.isinf(reach([1.0, 5.0, 0.0]))  # radius 2.6 mm
    assert math.isinf(reach([0.0, 19.9, 0.0]))  # radius 9.95 mm, just too tight


def test_behind_is_infinite_straight_back_and_the_long_arc_beside():
    assert math.isinf(reach([-5.0, 0.0, 0.0]))
    # Beside and behind: the long arc (more than half a turn) of radius >= 10 mm.
    point = np.array([-5.0, 30.0, 0.0])
    phi = math.atan2(30.0, -5.0)
    distance = float(np.linalg.norm(point))
    assert reach(point) == pytest.approx(distance * phi / math.sin(phi))
    assert reach(point) > distance


def test_the_curvature_budget_limits_the_turn():
    assert math.isfinite(reach([10.0, 10.0, 0.0], turn_left=math.pi / 2 + 1e-9))
    assert math.isinf(reach([10.0, 10.0, 0.0], turn_left=1.0))
    assert math.isinf(reach([-5.0, 30.0, 0.0], turn_left=math.pi))  # the long arc turns > pi


def test_distance_is_vectorised_over_nodes():
    positions = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    tangents = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    got = reachability_distance(positions, tangents, np.array([7.0, 0.0, 0.0]), KAPPA)
    np.testing.assert_allclose(got, [7.0, np.inf, 2.0])


def test_twist_lead_is_the_twist_at_full_torsion():
    lead = twist_lead(np.array([0.0, 3.0, 3.0, 0.1]), np.array([5.0, 0.0, 3.0, 0.1]), 0.05, 1.0)
    np.testing.assert_allclose(lead, [math.pi / 2 / 0.05, 0.0, math.pi / 4 / 0.05, 0.0])


def random_tree(size: int, seed: int = 0) -> SearchTree:
    rng = np.random.default_rng(seed)
    start = pose_from_frame([0.0, 0.0, 80.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    tree = SearchTree(start, capacity=8)
    for _ in range(size - 1):
        parent = int(rng.integers(tree.size))
        step = np.array([2.0, rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)])
        tree.extend(parent, step[None], propagate(tree.poses[parent], step)[None])
    return tree


def test_a_chain_extends_the_tree_as_node_by_node():
    rng = np.random.default_rng(3)
    tree, chain = random_tree(50), random_tree(50)
    steps = np.column_stack([np.full(5, 2.0), rng.uniform(-0.2, 0.2, 5), rng.uniform(-0.1, 0.1, 5)])
    poses = integrate(tree.poses[7], steps)[1:]
    parent = 7
    for step, pose in zip(steps, poses, strict=True):
        parent = int(tree.extend(parent, step[None], pose[None])[0])
    np.testing.assert_array_equal(chain.extend(7, steps, poses), np.arange(50, 55))
    for name in ("poses", "axes", "dots", "norms", "parent", "steps", "curvature", "torsion"):
        assert getattr(tree, name).tobytes() == getattr(chain, name).tobytes(), name


@pytest.mark.parametrize("twist_aware", [False, True])
def test_prefiltered_nearest_node_is_the_exact_one(twist_aware):
    tree = random_tree(3000)
    tree.domain[::7] = 25.0  # some dynamic domains (squared radii)
    points = np.random.default_rng(1).uniform([-30, -30, 0], [30, 30, 100], (300, 3))
    unfiltered = RRTSettings(twist_aware=twist_aware, prefilter_min_nodes=10**9)
    exact = [NearestNodeSearch(tree, LIMITS, unfiltered)(p) for p in points]
    always = RRTSettings(twist_aware=twist_aware, prefilter_min_nodes=100, prefilter_backoff=0)
    filtered = [NearestNodeSearch(tree, LIMITS, always)(p) for p in points]
    assert filtered == exact
    assert any(node is not None for node in exact)


@pytest.mark.parametrize("twist_aware", [False, True])
@pytest.mark.parametrize("prefilter_min_nodes", [100, 10**9])
def test_best_of_many_points_is_the_best_single_search(twist_aware, prefilter_min_nodes):
    tree = random_tree(500)
    tree.domain[::5] = 25.0
    settings = RRTSettings(twist_aware=twist_aware, prefilter_min_nodes=prefilter_min_nodes)
    nearest = NearestNodeSearch(tree, LIMITS, settings)
    rng = np.random.default_rng(2)
    found = 0
    for _ in range(50):
        points = rng.uniform([-30, -30, 0], [30, 30, 100], (8, 3))
        singles = [nearest.best(p) for p in points]
        lengths = [length for _, length in singles]
        point, node = nearest.best_of(points)
        first = int(np.argmin(lengths))
        np.testing.assert_array_equal(point, points[first])
        assert node == singles[first][0]
        found += node is not None
    assert found > 10


def test_tree_arrays_grow_by_doubling():
    tree = random_tree(20)
    assert tree.size == 20 and len(tree.parent) == 32
    steps, poses = tree.path(19)
    np.testing.assert_allclose(integrate(poses[0], steps), poses, atol=1e-12)
    np.testing.assert_allclose(tree.curvature[19], np.abs(steps[:, 1]).sum())


# ----------------------------------------------------------------------------- draws


def test_sampled_controls_obey_every_bound():
    rng = np.random.default_rng(0)
    steps = sample_controls(
        rng, 20_000, 2.0, LIMITS, curvature_left=0.05, torsion_left=1.0, settings=DEFAULTS
    )
    assert steps.shape == (20_000, 3)
    np.testing.assert_array_equal(steps[:, 0], 2.0)
    assert np.all(np.abs(steps[:, 1]) <= 0.05)  # the total left binds
    assert np.all(np.abs(steps[:, 2]) <= 0.05 * 2.0)
    assert np.abs(steps[:, 2]).max() > 0.099  # the bound is reached, not just respected
    assert 0.2 < np.mean(steps[:, 1] == 0.0) < 0.3  # zero_probability of straight steps


def test_sampled_twist_steers_within_its_bound():
    rng = np.random.default_rng(1)
    steps = sample_controls(rng, 4000, 2.0, LIMITS, 3.0, 0.03, 1.2, settings=DEFAULTS)
    assert np.all(np.abs(steps[:, 2]) <= 0.03)
    assert np.mean(steps[:, 2] == 0.03) > 0.4


def test_twist_towards_points_the_normal_at_the_target():
    pose = pose_from_frame([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])  # n = +y

    def twist(point, previous=0.0, hysteresis=DEFAULTS.twist_hysteresis):
        return twist_towards(pose, np.array(point), previous, hysteresis=hysteresis)

    assert twist([10.0, -3.0, 0.0]) == pytest.approx(0.0)
    assert abs(twist([10.0, 0.0, 3.0])) == pytest.approx(math.pi / 2)
    # Twisting by w turns n into n cos w + b sin w: +pi/4 points n (or -n) at y = z.
    assert twist([10.0, -1.0, -1.0]) == pytest.approx(math.pi / 4)
    assert twist([10.0, 1.0, 1.0], previous=0.01) == pytest.approx(math.pi / 4)
    # The longer way round when it keeps the sign of the previous twist (hysteresis), and only
    # within the hysteresis.
    assert twist([10.0, 1.0, 1.0], previous=-0.01) == pytest.approx(-3 * math.pi / 4)
    assert twist([10.0, 1.0, 1.0], previous=-0.01, hysteresis=0.5) == pytest.approx(math.pi / 4)
    assert twist([10.0, 0.0, 0.0]) is None


def test_arc_point_follows_the_reachability_arc():
    pose = pose_from_frame([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    target = np.array([10.0, 10.0, 0.0])  # a quarter turn on the radius-10 circle
    aim = arc_point(pose, target, 2.0, KAPPA)
    np.testing.assert_allclose(aim, [10 * math.sin(0.2), 10 * (1 - math.cos(0.2)), 0.0])
    np.testing.assert_allclose(arc_point(pose, np.array([30.0, 0, 0]), 2.0, KAPPA), [2, 0, 0])
    assert arc_point(pose, np.array([1.0, 0.5, 0.0]), 2.0, KAPPA) is None  # too sharp
    assert arc_point(pose, np.array([-3.0, 0.0, 0.0]), 2.0, KAPPA) is None


def test_targets_lie_in_the_free_volume_or_the_entry_region(problems):
    problem = problems("two-walls")
    sampler = TargetSampler(problem, np.random.default_rng(0), DEFAULTS, 2.0, 1.8, Footprints())
    draws = [sampler.next() for _ in range(3000)]
    points = np.array([p for p, _ in draws])
    entry = np.array([goal for _, goal in draws])
    assert 0.03 < entry.mean() < 0.07
    free = points[~entry]
    assert problem.implant.mesh.contains(free).all()
    for obstacle in problem.obstacles:
        assert not obstacle.mesh.contains(free).any()
    offset = problem.entry.plane_offset(points[entry])
    assert np.all((offset >= 0) & (offset <= 2.0))
    assert np.all(problem.entry.inside_margin(points[entry]) >= 1.8 - 1e-9)


def test_bridge_targets_lie_in_the_slot_between_the_obstacles(problems):
    problem = problems("narrow-passage")  # slabs x < 6 and x > 12 at z 30..34 mm
    sampler = TargetSampler(problem, np.random.default_rng(1), DEFAULTS, 2.0, 1.8, Footprints())
    bridges = sampler.bridge_points()
    assert len(bridges) > 5
    assert np.all((bridges[:, 0] > 6) & (bridges[:, 0] < 12))
    assert np.all((bridges[:, 2] > 30) & (bridges[:, 2] < 34))
    assert sampler.free(bridges).all()
    single = problems("homotopy")  # one convex obstacle: no bridges
    other = TargetSampler(single, np.random.default_rng(1), DEFAULTS, 2.0, 1.8, Footprints())
    assert len(other.bridge_points()) == 0


SLOT = Path(__file__).parents[1] / "benchmarks" / "scenarios" / "narrow-slot-4.25mm.yaml"


def test_passages_lie_across_the_slot_with_the_through_axis_towards_the_entry():
    problem = load_scenario(SLOT)  # slabs x < 6 and x > 10.25 at z 30..34 mm, entry at z 0
    sampler = TargetSampler(problem, np.random.default_rng(1), DEFAULTS, 2.0, 1.8, Footprints())
    bridges = sampler.bridge_points()[:8]
    obstacles = rrt_checker(problem).obstacles
    passages = find_passages(bridges, obstacles, lambda p: ~sampler.free(p), problem.entry.normal)
    assert len(passages) == len(bridges)
    np.testing.assert_allclose(passages.centers[:, 0], 8.125, atol=0.05)  # the gap's middle
    np.testing.assert_allclose(np.abs(passages.gaps), [[1.0, 0.0, 0.0]] * 8, atol=1e-9)
    np.testing.assert_allclose(passages.throughs, [[0.0, 0.0, -1.0]] * 8, atol=1e-9)
    np.testing.assert_allclose(passages.walls, 2.0, atol=0.15)  # the slabs are 4 mm thick
    assert len(find_passages(np.zeros((0, 3)), obstacles, sampler.free, problem.entry.normal)) == 0


def test_a_passage_line_aims_ahead_of_the_foot_point():
    line = PassageLine(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, -1.0]), -12, 4, 6)
    np.testing.assert_allclose(line.approach, [0, 0, 12])
    np.testing.assert_allclose(line.aim(np.array([3.0, 1.0, 2.0])), [0, 0, -4])
    np.testing.assert_allclose(line.aim(np.array([0.0, 0.0, 40.0])), [0, 0, 6])  # before start
    assert line.along(np.array([5.0, 0.0, -3.0])) == 3.0


def test_passage_iterations_pass_the_narrowed_slot():
    problem = load_scenario(SLOT)
    result = plan_rrt(problem, bounded(0, 400))
    assert result.solved
    assert verify_plan(problem, result.to_plan(problem)).valid
    without = plan_rrt(problem, bounded(0, 400, passage_bias=0.0))
    assert not without.solved


def test_an_unsolved_ribbon_says_where_it_stopped_and_which_gap_blocks_it():
    problem = load_scenario(SLOT)
    wide = replace(problem, scenario=problem.scenario.model_copy(update={"clearance": 1.5}))
    reason = plan_rrt(wide, bounded(0, 20, passage_after=0)).ribbons[0].reason
    assert "it came closest to the entry plane (36.4 mm from it) at (4.3, 11.8, 36.4) mm" in reason
    assert "rad of total curvature and 0.00 rad of total torsion left" in reason
    assert "10 mm straight on from there it would come closer than the clearance to " in reason
    assert "to obstacles[0]; that point is 6.3 mm from the gap at (8.1, 14.2, 32.0)" in reason
    assert "4.25 mm wide along [-1.0, 0.0, 0.0]" in reason
    assert "too narrow for its thickness 2.5 mm plus twice the clearance 1.5 mm" in reason
    settings = bounded(0, 10)
    attempt = first_attempt(problem, settings)
    search = RibbonSearch(attempt, 0)
    assert search._gap_ahead(np.array([8.0, 0.0, 40.0])) == ""  # no passages looked for yet
    search._passage_line()
    text = search._gap_ahead(np.array([8.0, 0.0, 40.0]))
    assert "0.38 mm of play a side (thickness 2.5 mm, clearance 0.5 mm)" in text
    assert search._gap_ahead(np.array([8.0, 0.0, 25.0])) == ""  # past the gap
    piece = search._ahead(problem.ribbons[0].start[None])  # straight down the middle: clear
    assert attempt.checker.blocker(piece, np.zeros(1), 0) is None
    across = piece + np.array([0.0, 0.0, -50.0])  # down at x = 0, into the slab x < 6 mm
    assert attempt.checker.blocker(across, np.zeros(1), 0) == "obstacles[0]"


def test_footprints_mark_points_inside_a_planned_ribbon(problems):
    spec = problems("no-obstacle").ribbons[0]
    poses = integrate(spec.start, np.tile([2.0, 0.0, 0.0], (10, 1)))
    footprints = Footprints()
    footprints.add(poses, spec.width, spec.thickness, 0.5)
    inside = poses[4, :3, 3] + 3.0 * poses[4, :3, 2]  # 3 mm along the 7.5 mm width
    outside = poses[4, :3, 3] + 3.0 * poses[4, :3, 1]  # 3 mm along the 2.5 mm thickness
    assert footprints.occupied(np.stack([inside, outside])).tolist() == [True, False]


# ----------------------------------------------------------------------------- geometry


def distance_to_hull(point: np.ndarray, vertices: np.ndarray) -> float:
    """Exact distance (mm) from a point to the hull of (8, 3) vertices (0 inside)."""
    result = coal.DistanceResult()
    request = coal.DistanceRequest()
    return coal.distance(
        coal.Sphere(1e-9),
        coal.Transform3s(np.eye(3), point),
        ConvexPieces(vertices[None]).convexes[0],
        coal.Transform3s(),
        request,
        result,
    )


@pytest.mark.parametrize("step", [[2.0, 0.2, 0.0], [2.0, 0.2, 0.1], [2.0, -0.05, 0.1]])
def test_sub_piece_hulls_hold_the_swept_volume_within_the_hull_error(step):
    width, thickness = 15.0, 2.5  # six channels
    step = np.array(step)
    pose = pose_from_frame([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    radius = section_corner_radius(width, thickness)
    counts, errors = edge_subdivision(step[None], radius)
    assert errors[0] <= MAX_HULL_ERROR
    vertices = edge_vertices(pose, step, int(counts[0]), width, thickness)
    # Corners of dense cross-sections along the step, each against its own sub-piece.
    fractions = np.linspace(0.0, 1.0, 41)
    corners = piece_vertices(arc_points(pose, step, fractions), width, thickness)[:, :4]
    piece = np.minimum((fractions[:-1] * counts[0]).astype(int), counts[0] - 1)
    worst = max(
        distance_to_hull(corner, vertices[p])
        for p, rect in zip(piece, corners, strict=True)
        for corner in rect
    )
    assert worst <= errors[0] + 1e-9
    unsplit = hull_error(step, 1, radius)[0]
    assert unsplit > MAX_HULL_ERROR or counts[0] == 1


def test_implant_depth_bound_never_exceeds_the_wall_distance(problems):
    problem = problems("implant-fig8")
    bound = problem.depth_bound
    wall = mesh_solid(problem.extended_implant)
    rng = np.random.default_rng(3)
    centres = rng.uniform([-20, -20, 3], [20, 20, 90], (300, 3))
    tangents = rng.normal(size=(300, 3))
    binormals = np.cross(tangents, rng.normal(size=(300, 3)))
    starts = pose_from_frame(centres, tangents, binormals)
    step = np.array([2.0, 0.15, 0.02])
    vertices = np.stack(
        [piece_vertices(np.stack([s, propagate(s, step)]), 7.5, 2.5)[0] for s in starts]
    )
    lower = bound.lower_bound(vertices)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    pieces = ConvexPieces(vertices)
    for i in np.flatnonzero(lower > 0):
        result.clear()
        exact = coal.distance(
            wall.geometry, wall.transform, pieces.convexes[i], coal.Transform3s(), request, result
        )
        assert lower[i] <= exact + 1e-9
    assert (lower > 0).sum() > 100


@pytest.mark.parametrize("name", ["implant-fig8", "two-walls"])
def test_depth_bound_containment_equals_the_mesh_test(problems, name):
    problem = problems(name)
    bound = problem.depth_bound
    assert bound is problem.depth_bound  # built once
    low, high = problem.extended_implant.bounds
    points = np.random.default_rng(5).uniform(low - 2.0, high + 2.0, (4000, 3))
    for mesh, inscribed in ((problem.implant.mesh, True), (problem.extended_implant, False)):
        inside = bound.contains(points, mesh, inscribed)
        np.testing.assert_array_equal(inside, mesh.contains(points))
    assert (bound.lower_bound(points[:, None, :]) > 0).sum() > 500  # most decided analytically


def test_dwell_boxes_and_earlier_ribbons_are_obstacles(problems):
    problem = problems("multi-ribbon")
    checker = rrt_checker(problem)
    for i, spec in enumerate(problem.ribbons):
        checker.fixed.add(dwell_vertices(spec)[None], 0.0, i)
    second = problem.ribbons[1]
    # A piece overlapping ribbon r2's start cross-section is in collision for r1 and r3 but
    # not for r2 itself (its own dwell segment is adjacent, not an obstacle).
    piece = piece_vertices(
        np.stack([second.start, propagate(second.start, [2.0, 0, 0])]),
        second.width,
        second.thickness,
    )
    assert not checker.free(piece, np.zeros(1), owner=0)
    assert checker.free(piece, np.zeros(1), owner=1)
    assert not checker.free(piece, np.zeros(1), owner=2)
    # Once r2's path is fixed, its swept pieces are obstacles for the others.
    steps = np.tile([2.0, 0.0, 0.0], (30, 1))
    poses = integrate(second.start, steps)
    vertices, errors = path_pieces(poses, steps, second.width, second.thickness)
    checker.fixed.add(vertices, errors, 1)
    middle = piece_vertices(poses[15:17], second.width, second.thickness)
    assert not checker.free(middle, np.zeros(1), owner=0)
    assert checker.free(middle, np.zeros(1), owner=1)
    # A piece beside it, clear by more than the clearance and margin, is free.
    offset = poses[15:17].copy()
    offset[:, :3, 3] += (second.width + problem.clearance + RRT_MARGIN + 0.05) * offset[:, :3, 2]
    beside = piece_vertices(offset, second.width, second.thickness)
    assert checker.free(beside, np.zeros(1), 0)
    # The checker keeps the distance it was built with, or the one a check asks for.
    assert checker.distance == problem.clearance + RRT_MARGIN
    assert not checker.free(beside, np.zeros(1), 0, distance=checker.distance + 0.1)
    wider = PieceChecker(problem, checker.distance + 0.1)
    wider.fixed.add(vertices, errors, 1)
    assert not wider.free(beside, np.zeros(1), 0)


def test_first_blocked_and_blocked_agree_with_piece_by_piece_checks(problems):
    problem = problems("two-walls")
    checker = rrt_checker(problem)
    spec = problem.ribbons[0]
    # A straight run from the start: its pieces go from clear to through the implant wall.
    steps = np.tile([2.0, 0.0, 0.0], (60, 1))
    poses = integrate(spec.start, steps)
    vertices = piece_vertices(poses, spec.width, spec.thickness)
    errors = np.zeros(len(vertices))
    single = np.array([not checker.free(v[None], errors[:1], 0) for v in vertices])
    assert single.any() and not single.all()
    np.testing.assert_array_equal(checker.blocked(vertices, errors, 0), single)
    assert checker.first_blocked(vertices, errors, 0) == int(np.argmax(single))
    clear = int(np.argmax(single))
    assert checker.first_blocked(vertices[:clear], errors[:clear], 0) == clear
    assert checker.free(vertices[:clear], errors[:clear], 0)
    assert not checker.free(vertices, errors, 0)


def test_first_blocked_ahead_agrees_with_separate_checks(problems):
    problem = problems("two-walls")
    checker = rrt_checker(problem)
    spec = problem.ribbons[0]
    poses = integrate(spec.start, np.tile([2.0, 0.05, 0.02], (40, 1)))
    vertices = piece_vertices(poses, spec.width, spec.thickness)
    errors = np.full(len(vertices), 0.01)
    ends = poses[1:].copy()
    ends[:, :3, 3] += 10.0 * ends[:, :3, 0]
    ahead = piece_vertices(np.stack([poses[1:], ends]), spec.width, spec.thickness)[0]
    after = np.arange(1, len(ahead) + 1)
    first, blocked = checker.first_blocked_ahead(vertices, errors, ahead, after, 0)
    assert first == checker.first_blocked(vertices, errors, 0) < len(vertices)
    decided = after <= first
    assert decided.any() and not decided.all()
    np.testing.assert_array_equal(
        blocked[decided], checker.blocked(ahead, np.zeros(40), 0)[decided]
    )
    assert not blocked[~decided].any()


def test_step_transforms_are_kinematics_step_transform_bit_for_bit():
    rng = np.random.default_rng(11)
    steps = np.column_stack(
        [rng.uniform(0.01, 3.0, 500), rng.uniform(-0.4, 0.4, 500), rng.uniform(-0.2, 0.2, 500)]
    )
    steps[rng.uniform(size=500) < 0.3, 1] = 0.0
    steps[rng.uniform(size=500) < 0.3, 2] = -0.0
    steps[:5, 1:] = [[1e-9, 0.0], [0.0, 0.0], [0.099, 0.0], [0.1, 0.0], [2.5, 1.0]]  # small, large
    assert step_transforms(steps).tobytes() == step_transform(steps).tobytes()


def test_best_step_is_the_closest_of_the_candidates():
    rng = np.random.default_rng(12)
    pose = pose_from_frame(np.zeros(3), [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    aim = np.array([3.0, -1.0, 1.5])
    controls = sample_controls(rng, 16, 2.0, LIMITS, 3.0, 2.0, 0.3, settings=DEFAULTS)
    best, along, error = best_step(pose, aim, controls, 1.5)
    counts, errors = edge_subdivision(controls, 1.5)
    count = int(counts.max())
    ends = propagate(pose, controls)
    assert best == int(np.argmin(np.linalg.norm(ends[:, :3, 3] - aim, axis=1)))
    fractions = np.arange(1, count + 1)[:, None] / count
    np.testing.assert_array_equal(along, propagate(pose, fractions * controls[best]))
    assert error == pytest.approx(errors[best] * (counts[best] / count) ** 2, rel=1e-15)
    assert error <= MAX_HULL_ERROR


def test_a_connect_keeps_the_steps_before_the_first_blocked_edge(problems):
    problem = problems("two-walls")
    settings = bounded(0, 10)
    attempt = first_attempt(problem, settings)
    search = RibbonSearch(attempt, 0)
    start = search.tree.poses[0]
    far = start[:3, 3] + 200.0 * start[:3, 0]  # straight ahead, beyond the implant wall
    assert search._connect(0, far, toward_entry=False) is None
    tree = search.tree
    assert tree.size > 1
    steps, poses = tree.path(tree.size - 1)
    np.testing.assert_allclose(integrate(start, steps), poses, atol=1e-9)
    spec = problem.ribbons[0]
    vertices, errors = path_pieces(poses, steps, spec.width, spec.thickness)
    assert attempt.checker.free(vertices, errors, 0)
    assert poses[-1, 2, 3] > 67.0  # it stopped above the upper wall (z 63..67)
    assert tree.domain[tree.size - 1] == settings.domain_radius**2


def test_goal_step_ends_exactly_on_the_entry_plane(problems):
    entry = problems("implant-fig8").entry
    rng = np.random.default_rng(5)
    count = 200
    starts = pose_from_frame(
        np.column_stack([rng.uniform(-10, 10, (count, 2)), rng.uniform(0.05, 1.5, count)]),
        np.column_stack([rng.uniform(-0.5, 0.5, (count, 2)), -np.ones(count)]),
        np.column_stack([rng.normal(size=(count, 2)), np.zeros(count)]),
    )
    steps = np.column_stack(
        [np.full(count, 2.0), rng.uniform(-0.2, 0.2, count), rng.uniform(-0.1, 0.1, count)]
    )
    crossing = entry.plane_offset(propagate(starts, steps)[:, :3, 3]) > 0
    fraction = entry_fraction(starts[crossing], steps[crossing], entry)
    ends = propagate(starts[crossing], fraction[:, None] * steps[crossing])
    assert crossing.sum() > 150
    assert np.all((fraction > 0) & (fraction <= 1))
    np.testing.assert_array_less(np.abs(entry.plane_offset(ends[:, :3, 3])), 1e-9)


def test_entry_rule_needs_the_cross_section_inside_and_the_tangent_out(problems):
    problem = problems("implant-fig8")
    entry, spec = problem.entry, problem.ribbons[0]
    down = pose_from_frame([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    assert entry_ok(down, spec.width, spec.thickness, entry, 0.52)
    edge = down.copy()
    edge[:3, 3] = [23.0, 0.0, 0.0]
    assert not entry_ok(edge, spec.width, spec.thickness, entry, 0.52)
    up = pose_from_frame([0.0, 0.0, 0.0], [0.0, 0.3, 1.0], [0.0, 1.0, -0.3])
    assert not entry_ok(up, spec.width, spec.thickness, entry, 0.52)


# ----------------------------------------------------------------------------- settings


@pytest.mark.parametrize(
    "changes",
    [
        {"seed": -1},
        {"seed": 1.5},
        {"time_limit": 0},
        {"max_iterations": 0},
        {"controls_per_extension": 0},
        {"goal_bias": 1.5},
        {"step_length": 0.0},
        {"step_length": math.inf},
        {"order": "random"},
        {"clock": "sun"},
        {"attempts": 0},
        {"blocked_iterations": 0},
        {"connect_steps": 0},
        {"first_run": 1.0},
        {"goal_candidates": 0},
        {"domain_radius": 0.0},
        {"lookahead": math.inf},
        {"twist_aware": 1},
        {"twist_tolerance": -1.0},
        {"restart_iterations": -1},
        {"restart_growth": 0},
        {"prefilter_min_nodes": 8},  # fewer than the prefilter's neighbours
        {"prefilter_neighbours": 0},
        {"prefilter_rebuild": 0},
        {"prefilter_backoff": -1},
        {"initial_capacity": 0},
        {"batch_size": 0},
        {"first_batch_size": 2048},  # more than batch_size
        {"bridge_pairs": -1},
        {"bridge_scale": 0.0},
        {"max_empty_batches": 0},
        {"zero_probability": 1.5},
        {"steer_probability": -0.1},
        {"twist_hysteresis": math.nan},
        {"passage_bias": 1.5},
        {"passage_after": -1},
        {"passage_points": 0},
        {"passage_lead": math.inf},
        {"passage_lookahead": 0.0},
    ],
)
def test_bad_settings_are_value_errors(changes):
    with pytest.raises(ValueError, match=f"^{next(iter(changes))} must"):
        RRTSettings(**changes)


def test_every_setting_is_documented_with_its_default_kept():
    doc = RRTSettings.__doc__
    for field in fields(RRTSettings):
        assert f"        {field.name}: " in doc, field.name
    assert (DEFAULTS.connect_steps, DEFAULTS.first_run, DEFAULTS.goal_candidates) == (100, 2, 8)
    assert (DEFAULTS.domain_radius, DEFAULTS.lookahead, DEFAULTS.twist_tolerance) == (5, 10, 2)
    assert (DEFAULTS.restart_iterations, DEFAULTS.restart_growth) == (1500, 2)
    assert (DEFAULTS.steer_probability, DEFAULTS.zero_probability) == (0.65, 0.25)


def test_restarts_follow_the_settings(problems):
    problem = problems("two-walls")
    result = plan_rrt(problem, bounded(3, 250, restart_iterations=100, restart_growth=1))
    assert result.ribbons[0].extra["rrt"]["restarts"] == 2  # after iterations 100 and 200
    assert plan_rrt(problem, bounded(3, 250)).ribbons[0].extra["rrt"]["restarts"] == 0


def test_step_length_above_max_step_is_a_value_error(problems):
    with pytest.raises(ValueError, match="max_step"):
        plan_rrt(problems("no-obstacle"), RRTSettings(step_length=3.0))


def test_planning_orders_by_distance_to_the_entry(problems):
    problem = problems("implant-fig8")
    starts = np.stack([r.start[:3, 3] for r in problem.ribbons])
    distance = entry_distance(problem.entry, starts)
    farthest = planning_order(problem, "farthest")
    assert list(distance[list(farthest)]) == sorted(distance, reverse=True)
    assert planning_order(problem, "nearest") == tuple(np.argsort(distance, kind="stable"))
    assert planning_order(problem, "given") == tuple(range(6))


# ----------------------------------------------------------------------------- end to end


@pytest.mark.parametrize(
    "name",
    [n for n in builtin_scenarios() if not n.startswith("design")],  # design: no ribbons
)
def test_every_builtin_scenario_is_solved_and_verified(problems, name):
    problem = problems(name, 2 if name.startswith("implant") else None)
    seed, iterations = END_TO_END[name]
    result = plan_rrt(problem, bounded(seed, iterations))
    assert result.statuses == (status.SOLVED,) * len(problem.ribbons)
    plan = result.to_plan(problem)
    assert plan.ribbons == result.ribbons  # the RRT's ribbons are the plan's
    report = verify_plan(problem, plan)
    assert report.valid, report.violations[:3]
    for ribbon in result.ribbons:
        np.testing.assert_allclose(integrate(ribbon.poses[0], ribbon.steps), ribbon.poses)
        assert abs(problem.entry.plane_offset(ribbon.poses[-1, :3, 3])) < 1e-9
        stats = ribbon.extra["rrt"]
        assert list(stats) == ["status", "iterations", "tree_size", "collision_queries", "restarts"]
        assert stats["collision_queries"] > 0 and stats["tree_size"] >= len(ribbon.steps)
    assert len(result.ribbon_times) == len(problem.ribbons)
    assert 0 < sum(result.ribbon_times) <= result.time


def test_six_channel_implant_is_solved_and_verified(problems):
    problem = problems("implant-fig8")
    result = plan_rrt(problem, bounded(0, 20_000))
    assert result.solved
    assert verify_plan(problem, result.to_plan(problem)).valid


def test_same_seed_same_plan_other_seed_other_plan(problems):
    problem = problems("multi-ribbon")
    first, second, other = (plan_rrt(problem, bounded(seed, 5_000)) for seed in (3, 3, 4))
    text = [plan_to_json(result.to_plan(problem)) for result in (first, second, other)]
    assert text[0] == text[1]
    assert text[0] != text[2]


def test_time_limit_only_cuts_a_run_short(problems):
    problem = problems("no-obstacle")
    unlimited = plan_rrt(problem, bounded(2, 2_000))
    limited = plan_rrt(problem, RRTSettings(seed=2, max_iterations=2_000, time_limit=60.0))
    np.testing.assert_array_equal(unlimited.ribbons[0].steps, limited.ribbons[0].steps)


def test_unsolved_ribbon_is_a_status_and_a_failed_plan_ribbon(problems):
    problem = problems("two-walls")
    result = plan_rrt(problem, bounded(0, 5))
    ribbon = result.ribbons[0]
    assert rrt_status(ribbon) == status.MAX_ITERATIONS and not result.solved
    assert ribbon.status == FAILED and ribbon.reason.startswith("max_iterations: ")
    assert ribbon.steps.shape == (0, 3) and ribbon.poses.shape == (0, 4, 4)
    plan = result.to_plan(problem)
    assert plan.status == "failed" and plan.ribbons[0].status == FAILED
    assert plan.ribbons[0].reason.startswith("max_iterations")
    assert verify_plan(problem, plan).valid  # nothing solved, nothing to break


def test_timeout_is_a_status(problems):
    result = plan_rrt(problems("two-walls"), RRTSettings(time_limit=1e-9))
    assert result.statuses == (status.TIMEOUT,)
    assert status.TIMEOUT in status.DESCRIPTIONS


def test_the_time_limit_is_measured_on_the_chosen_clock(problems, monkeypatch):
    from ribbonplan.planning.rrt import settings as rrt_settings

    problem = problems("narrow-passage")  # never solved within 50 iterations
    short = dict(seed=0, max_iterations=50, time_limit=1e-9)
    cpu = plan_rrt(problem, RRTSettings(**short, clock="cpu"))
    assert cpu.statuses == (status.TIMEOUT,) and "s of CPU time" in cpu.ribbons[0].reason
    monkeypatch.setitem(rrt_settings.CLOCKS, "cpu", lambda: 0.0)  # a clock that stands still
    stopped = plan_rrt(problem, RRTSettings(**short, clock="cpu"))
    assert stopped.statuses == (status.MAX_ITERATIONS,)
    assert plan_rrt(problem, RRTSettings(**short)).statuses == (status.TIMEOUT,)  # wall


def test_start_in_collision_is_invalid_start(problems):
    problem = problems("two-walls")
    spec = problem.ribbons[0]
    start = spec.start.copy()
    start[:3, 3] = [-13.0, 0.0, 60.0]  # its dwell segment (z 60..70) crosses the upper wall
    broken = replace(problem, ribbons=(replace(spec, start=start),))
    result = plan_rrt(broken, bounded(0, 100))
    assert result.statuses == (status.INVALID_START,)
    assert result.ribbons[0].extra["rrt"]["iterations"] == 0
    assert "dwell segment" in result.to_plan(broken).ribbons[0].reason


def test_progress_reports_every_hundred_iterations_and_at_the_end(problems):
    problem = problems("two-walls")
    calls: list[tuple[str, int, int]] = []
    result = plan_rrt(problem, bounded(3, 250), progress=lambda *args: calls.append(args))
    assert result.statuses == (status.MAX_ITERATIONS,)
    assert [c[1] for c in calls] == [100, 200, 250]
    assert calls[-1] == ("r1", 250, result.ribbons[0].extra["rrt"]["tree_size"])


def test_failed_ribbons_stay_failed_and_the_rest_are_planned(problems):
    problem = problems("multi-ribbon")
    spec = problem.ribbons[0]
    broken = replace(problem, ribbons=(replace(spec, dwell_length=200.0), *problem.ribbons[1:]))
    result = plan_rrt(broken, bounded(0, 5_000))
    assert result.statuses == (status.INVALID_START, status.SOLVED, status.SOLVED)
    plan = result.to_plan(broken)
    assert plan.status == "partial"


def test_results_must_match_the_problem_they_are_planned_for(problems):
    problem = problems("no-obstacle")
    result = plan_rrt(problem, bounded(0, 10))
    other = replace(problem, ribbons=(RibbonSpec("other", 3, 7.5, 2.5, np.eye(4), 0.0),))
    with pytest.raises(ValueError, match="ribbons"):
        result.to_plan(other)


def test_a_blocked_ribbon_is_planned_first_in_the_next_attempt(problems, monkeypatch):
    """Ribbon 1 is made to fail whenever a ribbon was solved before it (as if blocked)."""
    problem = problems("multi-ribbon")
    run = RibbonSearch.run

    def blocked_run(self, max_iterations):
        blocked = self.index == 1 and len(self.attempt.footprints.poses) > 0
        ribbon = run(self, max_iterations)
        if blocked:
            stats = {**ribbon.extra["rrt"], "status": status.MAX_ITERATIONS}
            return failed_ribbon(self.spec, "max_iterations: blocked", {"rrt": stats})
        return ribbon

    monkeypatch.setattr(RibbonSearch, "run", blocked_run)
    names = [spec.name for spec in problem.ribbons]
    retried = plan_rrt(problem, bounded(0, 5_000, attempts=3))
    assert retried.solved and retried.attempts == 2
    assert retried.order == (names[1], names[0], names[2])
    assert retried.to_plan(problem).extra["stages"]["rrt"]["attempts"] == 2
    assert verify_plan(problem, retried.to_plan(problem)).valid
    once = plan_rrt(problem, bounded(0, 5_000, attempts=1))
    assert once.attempts == 1
    assert once.statuses == (status.SOLVED, status.MAX_ITERATIONS, status.SOLVED)


def test_a_ribbon_failing_first_or_with_an_invalid_start_is_not_retried(problems):
    problem = problems("multi-ribbon")
    spec = problem.ribbons[0]
    broken = replace(problem, ribbons=(replace(spec, dwell_length=200.0), *problem.ribbons[1:]))
    result = plan_rrt(broken, bounded(0, 5_000, attempts=3))
    assert result.attempts == 1
    assert plan_rrt(problems("two-walls"), bounded(0, 5, attempts=3)).attempts == 1
