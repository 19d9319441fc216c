"""Stage 2, the SQP optimizer: every Jacobian against finite differences, the paper's
qualitative results (Sec. VI), the never-worse rule and the plan it hands on.

Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import copy
import json
import logging
import math

import numpy as np
import pytest

from ribbonplan import lie
from ribbonplan.io.plan import plan_to_dict
from ribbonplan.io.scenario import build_problem, load_scenario, parse_scenario
from ribbonplan.kinematics import integrate
from ribbonplan.planning.rrt import RRTSettings, plan_rrt
from ribbonplan.planning.sqp import SQPSettings, optimize
from ribbonplan.planning.sqp.discretize import (
    clip_steps,
    land_on_entry,
    resample,
    step_count,
    straight_line,
)
from ribbonplan.planning.sqp.inputs import starting_form
from ribbonplan.planning.sqp.model import CostAndConstraints, convexify, solve_qp
from ribbonplan.planning.sqp.qp import ClarabelQP, qp_solver
from ribbonplan.planning.terms import collision_world
from ribbonplan.planning.terms.collision import CollisionTerm
from ribbonplan.planning.terms.collision_world import CollisionWorld, hull_error_bound
from ribbonplan.planning.terms.dynamics import Dynamics, dynamics_jacobians, dynamics_residual
from ribbonplan.planning.terms.entry import EntryInside, EntryPlane, ExitAngle
from ribbonplan.planning.terms.objective import curvature_torsion_objective
from ribbonplan.planning.terms.variables import Iterate, Layout, local_frames, perturb, retract
from ribbonplan.plans import RibbonPlan
from ribbonplan.status import FALLBACK_INPUT, OPTIMIZED
from ribbonplan.testing import steps_to_entry
from ribbonplan.tolerances import sqp_distance
from ribbonplan.verifier import verify_plan

STRAIGHT = 1e-3  # rad: the paper's "zero" curvature and torsion

# --------------------------------------------------------------------------- problems

BASE = {
    "format": "ribbonplan/scenario-1",
    "name": "sqp-test",
    "units": "mm",
    "implant": {"box": {"center": [0, 0, 50], "size": [60, 60, 100]}},
    "entry": {
        "rectangle": {"center": [0, 0, 0], "normal": [0, 0, -1], "u": [1, 0, 0], "size": [60, 60]}
    },
    "obstacles": [],
    "channel": {"pitch": 2.5, "thickness": 2.5},
    "clearance": 0.5,
    "limits": {
        "max_step": 2.0,
        "max_curvature": 0.1,
        "max_torsion": 0.05,
        "max_total_curvature": 3.0,
        "max_total_torsion": 3.0,
    },
    "ribbons": [],
}


def ribbon(name: str, x: float, channels: int = 2, tilt: float = 0.0) -> dict:
    """A ribbon starting at (x, 0, 80) heading down (-z), its width along y (normal -x);
    ``tilt`` (rad) turns its start frame about a skew axis."""
    frame = lie.so3_exp(tilt * np.array([0.6, 0.3, 0.74]))
    return {
        "name": name,
        "channels": channels,
        "start": {
            "position": [x, 0, 80],
            "tangent": (frame @ [0, 0, -1]).tolist(),
            "binormal": (frame @ [0, 1, 0]).tolist(),
        },
        "dwell_length": 5,
    }


def problem_of(ribbons: list[dict], obstacles: list[dict] | None = None, entry=None):
    data = copy.deepcopy(BASE)
    data["ribbons"] = ribbons
    data["obstacles"] = obstacles or []
    if entry is not None:
        data["entry"] = entry
    return build_problem(parse_scenario(data), None)


def jittered(problem, count: int, rng, rotation: float = 0.03, shift: float = 0.2) -> Iterate:
    """Every ribbon straight down in ``count`` 2 mm steps, its poses 1.. moved at random."""
    poses, steps = [], []
    for spec in problem.ribbons:
        s = np.tile([2.0, 0.0, 0.0], (count, 1))
        p = integrate(spec.start, s)
        zeta = np.hstack(
            [rng.normal(scale=shift, size=(count, 3)), rng.normal(scale=rotation, size=(count, 3))]
        )
        p[1:] = perturb(p[1:], zeta)
        poses.append(p)
        steps.append(s)
    return Iterate(tuple(poses), tuple(steps))


def world_of(problem) -> CollisionWorld:
    return CollisionWorld(problem, sqp_distance(problem.clearance), cutoff=2.0)


def pose_columns(layout: Layout) -> np.ndarray:
    return np.concatenate(
        [(layout.pose_base[r][1:, None] + np.arange(6)).ravel() for r in layout.ribbons()]
    )


def assert_model_matches(term, layout, iterate, rng, columns, eps=1e-5, atol=2e-4):
    """The linearised group values change like the exact ones along random directions."""
    lin = term.convexify(iterate)
    assert lin.groups == len(term.value(iterate)) > 0
    like = getattr(term, "values_like", None)
    for _ in range(4):
        d = np.zeros(layout.size)
        d[columns] = rng.normal(size=len(columns))
        d /= np.linalg.norm(d)

        def exact(t: float, d=d):
            moved = retract(iterate, layout, t * d)
            return like(moved, iterate) if like is not None else term.value(moved)

        fd = (exact(eps) - exact(-eps)) / (2 * eps)
        model = (lin.group_values(eps * d) - lin.group_values(-eps * d)) / (2 * eps)
        np.testing.assert_allclose(model, fd, atol=atol, rtol=1e-3)


# --------------------------------------------------------------------------- kinematics


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def noisy_chain(rng, count: int = 6):
    start = lie.exp(np.array([10.0, -20.0, 50.0, 0.3, -0.2, 0.5]))
    steps = np.column_stack(
        [rng.uniform(1, 2, count), rng.uniform(-0.2, 0.2, count), rng.uniform(-0.1, 0.1, count)]
    )
    poses = integrate(start, steps)
    poses[1:] = lie.exp(rng.normal(scale=0.02, size=(count, 6))) @ poses[1:]
    return poses, steps


def test_dynamics_jacobians_match_finite_differences(rng):
    """dr/dxi_i = J_r^-1(r0) Ad(G^-1), dr/dxi_{i+1} = -J_r^-1(r0) Ad(G^-1),
    dr/du = J_r^-1(r0) J_r(twist(u)) B, for world-frame left increments."""
    poses, steps = noisy_chain(rng)
    prev, nxt, du = dynamics_jacobians(poses, steps)
    r0 = dynamics_residual(poses, steps)
    assert np.abs(r0).max() > 1e-3  # the residual is not zero: J_r^-1(r0) matters
    eps = 1e-6
    for i in range(len(steps)):
        fd_prev, fd_next, fd_u = np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 3))
        for j in range(6):
            e = np.zeros(6)
            e[j] = eps
            for which, fd in ((i, fd_prev), (i + 1, fd_next)):
                up, down = poses.copy(), poses.copy()
                up[which] = lie.exp(e) @ up[which]
                down[which] = lie.exp(-e) @ down[which]
                fd[:, j] = dynamics_residual(up, steps)[i] - dynamics_residual(down, steps)[i]
                fd[:, j] /= 2 * eps
        for j in range(3):
            up, down = steps.copy(), steps.copy()
            up[i, j] += eps
            down[i, j] -= eps
            fd_u[:, j] = dynamics_residual(poses, up)[i] - dynamics_residual(poses, down)[i]
            fd_u[:, j] /= 2 * eps
        np.testing.assert_allclose(prev[i], fd_prev, atol=1e-7)
        np.testing.assert_allclose(nxt[i], fd_next, atol=1e-7)
        np.testing.assert_allclose(du[i], fd_u, atol=1e-7)


def test_local_increments_are_world_increments_about_the_pose(rng):
    """perturb(X, zeta) = exp(A(p) zeta) X moves the position by dp and turns the frame by
    phi to first order."""
    poses, _ = noisy_chain(rng, 3)
    zeta = rng.normal(scale=1e-7, size=(4, 6))
    moved = perturb(poses, zeta)
    np.testing.assert_allclose(moved[:, :3, 3] - poses[:, :3, 3], zeta[:, :3], atol=1e-12)
    turned = moved[:, :3, :3] @ np.swapaxes(poses[:, :3, :3], 1, 2)
    np.testing.assert_allclose(lie.so3_log(turned), zeta[:, 3:], atol=1e-12)
    big = rng.normal(size=6)
    np.testing.assert_allclose(
        perturb(poses[0], big), lie.exp(local_frames(poses[0, :3, 3]) @ big) @ poses[0]
    )


def test_dynamics_term_linearization_in_qp_columns(rng):
    """The assembled dynamics rows (local increments of poses 1..T, steps) against
    finite differences of the residuals."""
    problem = problem_of([ribbon("a", 0.0), ribbon("b", -10.0)])
    iterate = jittered(problem, 6, rng)
    steps = tuple(s + rng.normal(scale=[0.1, 0.05, 0.02], size=s.shape) for s in iterate.steps)
    iterate = Iterate(iterate.poses, steps)
    layout = Layout([6, 6], [True, True])
    columns = np.arange(layout.size)
    columns = columns[np.isin(columns, np.concatenate(layout.abs_base), invert=True)]
    columns = columns[np.isin(columns, np.concatenate(layout.abs_base) + 6, invert=True)]
    assert_model_matches(Dynamics(layout), layout, iterate, rng, columns, eps=1e-6, atol=1e-7)


# --------------------------------------------------------------------------- entry


DISK = {"disk": {"center": [0, 0, 0], "normal": [0, 0, -1], "radius": 9, "max_exit_angle": 0.5}}


@pytest.mark.parametrize("entry", [None, DISK], ids=["rectangle", "disk"])
def test_entry_terms_match_finite_differences(rng, entry):
    problem = problem_of([ribbon("a", 1.0)], entry=entry)
    iterate = jittered(problem, 8, rng, rotation=0.1, shift=1.0)
    layout = Layout([8], [True])
    columns = layout.pose_base[0][-1] + np.arange(6)
    for term in (
        EntryPlane(layout, problem),
        EntryInside(layout, problem, 0.53),
        ExitAngle(layout, problem),
    ):
        assert_model_matches(term, layout, iterate, rng, columns, eps=1e-6, atol=1e-7)


# --------------------------------------------------------------------------- collision


def test_collision_world_keeps_the_sqp_distance_plus_hull_errors():
    """One distance, resolved once from the margin ladder, plus each piece's hull error."""
    problem = problem_of([ribbon("a", 0.0), ribbon("b", -10.0)])
    spec = problem.ribbons[0]
    hull = hull_error_bound(problem.limits, spec.width, spec.thickness)
    world = world_of(problem)
    assert world.distance == sqp_distance(problem.clearance, SQPSettings().margin)
    np.testing.assert_allclose(world.need(np.array([0])), world.distance + hull)
    np.testing.assert_allclose(world.need(np.array([0]), np.array([1])), world.distance + 2 * hull)


def _check_collision(problem, kind: str, rng, count: int = 8) -> None:
    iterate = jittered(problem, count, rng)
    layout = Layout([count] * len(problem.ribbons), [True] * len(problem.ribbons))
    term = CollisionTerm(kind, layout, world_of(problem), window=1.0)
    found = term.world.contacts(iterate, kind)
    assert len(found.distance) > 0, f"no {kind} contact within the cutoff"
    assert_model_matches(term, layout, iterate, rng, pose_columns(layout))


def test_signed_distance_gradient_box_piece_vs_box_obstacle(rng):
    obstacle = {"box": {"center": [4.5, 0, 60], "size": [4, 30, 4]}}
    _check_collision(problem_of([ribbon("a", 0.0)], [obstacle]), "obstacles", rng)


def test_signed_distance_gradient_piece_vs_implant_wall(rng):
    _check_collision(problem_of([ribbon("a", -27.0)]), "implant", rng)


def test_signed_distance_gradient_piece_vs_piece(rng):
    """Both ribbons move: the other witness point moves with its own piece's poses."""
    _check_collision(problem_of([ribbon("a", 0.0), ribbon("b", -4.0)]), "ribbons", rng)


def test_signed_distance_gradient_piece_vs_dwell_box(rng):
    """b's dwell box is tilted: a's start cross-section is not parallel to one of its faces
    (where the plane model of a flat contact is deliberately the worse of the vertices)."""
    problem = problem_of([ribbon("a", 0.0), ribbon("b", -4.5, tilt=0.05)])
    _check_collision(problem, "dwell", rng)


def test_clearances_measured_before_skip_only_what_they_decide(rng, monkeypatch):
    """A world that measured an iterate measures fewer wall clearances at a nearby one, with
    the same contacts and the same implant rows as a world that measures everything."""
    problem = problem_of([ribbon("a", -27.0), ribbon("b", 0.0)])
    layout = Layout([8, 8], [True, True])
    first = jittered(problem, 8, rng)
    moved = retract(first, layout, 1e-3 * rng.normal(size=layout.size))
    again = Iterate(moved.poses, moved.steps)  # the same point, nothing cached
    measured = {"pieces": [], "corners": []}

    def counted(name, function):
        def call(items, *args):
            measured[name].append(len(items))
            return function(items, *args)

        return call

    for name, attribute in (("pieces", "boundary_clearance"), ("corners", "_point_clearance")):
        function = getattr(collision_world, attribute)
        monkeypatch.setattr(collision_world, attribute, counted(name, function))
    seen, fresh = (CollisionTerm("implant", layout, world_of(problem), 1.0) for _ in range(2))
    seen.convexify(first)
    rows = seen.convexify(moved), fresh.convexify(again)
    assert measured["pieces"][1] < measured["pieces"][0] == measured["pieces"][2] == 16
    assert measured["corners"][1] < measured["corners"][0] == measured["corners"][2]
    found = seen.world.contacts(moved, "implant"), fresh.world.contacts(again, "implant")
    for name in found[0].__dataclass_fields__:
        np.testing.assert_array_equal(getattr(found[0], name), getattr(found[1], name))
    for name in ("rows", "cols", "values", "constant", "group"):
        np.testing.assert_array_equal(getattr(rows[0], name), getattr(rows[1], name))


# --------------------------------------------------------------------------- discretise


def test_resample_keeps_the_curve_and_lands_exactly(rng):
    problem = load_scenario("no-obstacle")
    spec = problem.ribbons[0]
    steps = np.column_stack(
        [rng.uniform(1.6, 1.9, 48), rng.uniform(-0.02, 0.02, 48), rng.uniform(-0.05, 0.05, 48)]
    )
    poses = integrate(spec.start, steps)
    count = step_count(steps[:, 0].sum(), 2.0)
    new_poses, new_steps = resample(poses, steps, count)
    assert len(new_steps) == count == math.ceil(steps[:, 0].sum() / 2.0)
    np.testing.assert_allclose(new_poses[[0, -1]], poses[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(new_steps[:, 0], steps[:, 0].sum() / count, rtol=1e-3)
    clipped = clip_steps(new_steps, problem.limits, 0.1)
    straight = straight_line(spec.start, problem.entry, 2.0)
    for candidate in (clipped, straight):
        landed = land_on_entry(spec.start, candidate, problem.entry, problem.limits, 0.1)
        end = integrate(spec.start, landed)[-1, :3, 3]
        assert abs(problem.entry.plane_offset(end)) < 1e-8
        np.testing.assert_array_equal(landed[:, 1:], candidate[:, 1:])
        assert np.all(landed[:, 0] <= 2.0) and np.all(landed[:, 0] >= 0.1)


# --------------------------------------------------------------------------- QP solvers


def _two_walls_model(settings: SQPSettings):
    """The convex model of the first SQP iteration on two-walls from the RRT's ribbon."""
    problem, rrt = _rrt("two-walls")
    poses, steps = starting_form(rrt.ribbons[0], problem.ribbons[0].start, problem, settings)
    layout = Layout([len(steps)], [True])
    world = world_of(problem)
    terms = CostAndConstraints(problem, layout, world, world.distance, settings)
    return convexify(terms, Iterate((poses,), (steps,)))


@pytest.mark.parametrize("box", [0.05, 1.0])
def test_clarabel_and_osqp_solve_the_same_qp(box):
    clarabel_settings = SQPSettings(qp_solver="clarabel")
    model = _two_walls_model(clarabel_settings)
    mu = clarabel_settings.initial_mu
    osqp_settings = SQPSettings(qp_solver="osqp", qp_tolerance=1e-9, qp_max_iterations=100_000)
    d_clarabel, gain_clarabel, qp = solve_qp(model, box, mu, clarabel_settings)
    _, gain_osqp, _ = solve_qp(model, box, mu, osqp_settings)
    assert isinstance(qp, ClarabelQP) and not qp.refines and qp.iterations > 0
    limit = box * model.box_scale
    assert np.all(np.abs(d_clarabel) <= limit + 1e-12)
    # Both reach the QP's optimum: the same model merit, and Clarabel's no worse. (Not the
    # same step: the poses have no curvature of their own, so the optimum is not unique.)
    assert gain_clarabel == pytest.approx(gain_osqp, rel=1e-5, abs=1e-9)
    assert gain_clarabel >= gain_osqp - 1e-9


def test_clarabel_updates_a_box_in_place_as_a_new_solve_would():
    settings = SQPSettings(qp_solver="clarabel")
    model = _two_walls_model(settings)
    reused = qp_solver(model, settings.initial_mu, settings)
    reused.solve(1.0, 1e-5)
    updated = reused.solve(0.1, 1e-5)
    fresh = qp_solver(model, settings.initial_mu, settings).solve(0.1, 1e-5)
    np.testing.assert_allclose(updated, fresh, atol=1e-7)
    assert reused.seconds > 0


def test_osqp_is_still_the_solver_of_earlier_plans():
    problem, rrt = _rrt("no-obstacle")
    result = optimize(problem, rrt.ribbons, SQPSettings(qp_solver="osqp"))
    assert result.status == OPTIMIZED and 0 < result.qp_time < result.time
    _assert_valid(problem, result)


# --------------------------------------------------------------------------- results


def _rrt(name: str, channels: int | None = None):
    """The RRT's ribbons (seed 0); its time limit is generous so that a loaded machine gets
    the same ribbons (the iteration limit, not the clock, bounds the run)."""
    problem = load_scenario(name, channels=channels)
    result = plan_rrt(problem, RRTSettings(seed=0, time_limit=300.0))
    assert result.solved
    return problem, result


def straight(ribbon_: RibbonPlan) -> bool:
    """Whether a ribbon's total curvature and torsion are the paper's "zero"."""
    totals = ribbon_.totals()
    return totals.total_curvature <= STRAIGHT and totals.total_torsion <= STRAIGHT


def _assert_valid(problem, result) -> None:
    assert result.valid is True
    report = verify_plan(problem, result.to_plan(problem))
    assert report.valid, report.violations


def test_no_obstacle_optimizes_to_a_straight_ribbon():
    problem, rrt = _rrt("no-obstacle")
    result = optimize(problem, rrt.ribbons)
    assert result.status == OPTIMIZED and not result.fell_back
    _assert_valid(problem, result)
    (ribbon_,) = result.ribbons
    assert straight(ribbon_)
    assert result.objective < result.objective_before


def test_two_walls_from_rrt_bends_less_without_torsion():
    problem, rrt = _rrt("two-walls")
    result = optimize(problem, rrt.ribbons)
    _assert_valid(problem, result)
    (ribbon_,) = result.ribbons
    assert ribbon_.totals().total_curvature < float(np.abs(rrt.ribbons[0].steps[:, 1]).sum())
    assert ribbon_.totals().total_torsion <= STRAIGHT
    assert result.objective < result.objective_before


def test_two_walls_from_a_straight_line_falls_back_flagged():
    """The paper's Fig. 6b: the straight initialisation cannot resolve the walls."""
    problem = load_scenario("two-walls")
    result = optimize(problem, None, SQPSettings(max_iterations=30))
    assert result.fell_back and result.status == FALLBACK_INPUT
    assert result.valid is False


def test_multi_ribbon_simultaneous_straightens_every_ribbon():
    problem, rrt = _rrt("multi-ribbon")
    result = optimize(problem, rrt.ribbons, SQPSettings(mode="simultaneous"))
    _assert_valid(problem, result)
    for ribbon_ in result.ribbons:
        assert straight(ribbon_)


def test_multi_ribbon_sequential_is_valid_and_never_worse():
    problem, rrt = _rrt("multi-ribbon")
    result = optimize(problem, rrt.ribbons, SQPSettings(mode="sequential", order="farthest"))
    _assert_valid(problem, result)
    for ribbon_ in result.ribbons:
        sqp = ribbon_.extra["sqp"]
        assert sqp["objective"] <= sqp["objective_before"]


@pytest.mark.parametrize(
    "settings",
    [SQPSettings(max_iterations=0), SQPSettings(constraint_tolerance=1e-30, max_iterations=20)],
    ids=["no-iterations", "impossible-tolerance"],
)
def test_a_broken_run_returns_the_input_ribbons_flagged(settings, caplog):
    problem, rrt = _rrt("no-obstacle")
    with caplog.at_level(logging.WARNING, logger="ribbonplan.planning.sqp"):
        result = optimize(problem, rrt.ribbons, settings)
    assert result.fell_back and result.status == FALLBACK_INPUT
    assert result.messages and "fallback" in caplog.text
    np.testing.assert_array_equal(result.ribbons[0].steps, rrt.ribbons[0].steps)
    assert not result.ribbons[0].extra["sqp"]["optimized"]
    assert result.objective == result.objective_before
    _assert_valid(problem, result)


def test_plan_carries_both_stages_and_is_reproducible(caplog):
    problem, rrt = _rrt("no-obstacle")
    with caplog.at_level(logging.DEBUG, logger="ribbonplan.planning.sqp.run"):
        first = optimize(problem, rrt.ribbons)
    assert "model chg" in caplog.text  # the per-term table
    second = optimize(problem, rrt.ribbons)
    earlier = {"rrt": rrt.stage_summary()}
    plans = [json.dumps(plan_to_dict(r.to_plan(problem, 1.0, earlier))) for r in (first, second)]
    assert plans[0] == plans[1]
    data = json.loads(plans[0])
    assert "time" not in plans[0]
    assert data["stages"]["sqp"]["status"] == OPTIMIZED
    assert data["stages"]["rrt"]["seed"] == 0
    extra = data["ribbons"][0]
    assert extra["sqp"]["objective"] < extra["sqp"]["objective_before"]
    assert extra["rrt"]["status"] == "solved"
    assert list(extra)[-2:] == ["rrt", "sqp"]
    assert list(extra["sqp"]) == [
        "optimized",
        "objective_before",
        "objective",
        "total_curvature",
        "total_torsion",
        "steps",
    ]
    (ribbon_,) = first.ribbons
    assert isinstance(ribbon_, RibbonPlan) and first.to_plan(problem).ribbons[0] is ribbon_
    objective = curvature_torsion_objective(ribbon_.steps, problem.weights)
    assert ribbon_.extra["sqp"]["objective"] == objective == first.objective
    assert first.history and all(h.time >= 0 for h in first.history)


def test_hand_built_steps_with_an_absent_ribbon():
    """Steps per ribbon (``None``: absent, e.g. an RRT failure) as the initialisation: the
    others are optimized around it, the absent one stays failed in the plan."""
    problem = load_scenario("multi-ribbon")
    turned = [steps_to_entry(problem, spec, turn=0.3, kappa=0.08) for spec in problem.ribbons]
    result = optimize(problem, [turned[0], None, turned[2]])
    assert [r.status for r in result.ribbons] == ["solved", "failed", "solved"]
    plan = result.to_plan(problem)
    assert plan.status == "partial"
    assert verify_plan(problem, plan).valid
    for ribbon_ in (result.ribbons[0], result.ribbons[2]):
        assert straight(ribbon_)


def test_settings_are_checked():
    with pytest.raises(ValueError, match="mode"):
        SQPSettings(mode="parallel")
    with pytest.raises(ValueError, match="box"):
        SQPSettings(initial_box=0.0)
    with pytest.raises(ValueError, match="qp_solver"):
        SQPSettings(qp_solver="gurobi")
