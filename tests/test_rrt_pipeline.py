"""Stage 1 (RRT): reachability distance, control sampling, the goal step, and every built-in
scenario planned end to end with a small budget and checked by the dense verifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.io.plan import plan_to_json
from ribbonplan.io.scenario import builtin_scenarios, load_scenario
from ribbonplan.io.schema import Entry, Limits
from ribbonplan.kinematics import propagate
from ribbonplan.planning.rrt import RRTSettings, plan_rrt, reachability_distance
from ribbonplan.planning.sampling import sample_controls
from ribbonplan.planning.validity import entry_fraction
from ribbonplan.verify import verify_plan

LIMITS = Limits(max_step=2.0, max_curvature=0.1, max_torsion=0.05, max_total_curvature=3.0,
                max_total_torsion=2.0)


def reach(point, turn_left=math.inf):
    return reachability_distance(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]),
                                 np.asarray(point, float), 0.1, turn_left)[0]


def test_reachability_straight_ahead_is_euclidean():
    assert reach([7.0, 0.0, 0.0]) == pytest.approx(7.0)


def test_reachability_quarter_turn_on_the_tightest_circle():
    # Radius 10 mm: the point (10, 10, 0) is a quarter turn away, arc length pi/2 * 10.
    assert reach([10.0, 10.0, 0.0]) == pytest.approx(math.pi / 2 * 10.0)


def test_reachability_too_tight_or_behind_is_infinite():
    assert math.isinf(reach([1.0, 5.0, 0.0]))  # needs a radius of 2.6 mm
    assert math.isinf(reach([-5.0, 0.0, 0.0]))  # straight behind


def test_reachability_respects_the_curvature_budget():
    assert math.isfinite(reach([10.0, 10.0, 0.0], turn_left=math.pi / 2 + 1e-9))
    assert math.isinf(reach([10.0, 10.0, 0.0], turn_left=1.0))


def test_sampled_controls_obey_every_bound():
    rng = np.random.default_rng(0)
    steps = sample_controls(rng, 10_000, 2.0, LIMITS, curvature_left=0.05, torsion_left=1.0)
    assert steps.shape == (10_000, 3)
    np.testing.assert_allclose(steps[:, 0], 2.0)
    assert np.all(np.abs(steps[:, 1]) <= 0.05 + 1e-15)  # the budget left binds
    assert np.all(np.abs(steps[:, 2]) <= 0.05 * 2.0 + 1e-15)
    assert np.abs(steps[:, 2]).max() > 0.09  # the bound is reached, not just respected


def test_goal_step_lands_on_the_plane():
    entry = EntryRegion.from_model(Entry.model_validate(
        {"rectangle": {"center": [0, 0, 0], "normal": [0, 0, -1], "u": [1, 0, 0],
                       "size": [60, 60]}}))
    pose = np.eye(4)
    pose[:3, :3] = [[0, 1, 0], [0, 0, 1], [-1, 0, 0]]  # t = -z, n = b x t
    pose[:3, 3] = [0, 0, 1.3]
    steps = np.array([[2.0, 0.15, 0.05], [2.0, -0.1, 0.0]])
    poses = np.stack([pose, pose])
    fraction = entry_fraction(poses, steps, entry)
    ends = propagate(poses, fraction[:, None] * steps)
    assert np.all((fraction > 0) & (fraction <= 1))
    np.testing.assert_allclose(entry.plane_offset(ends[:, :3, 3]), 0.0, atol=1e-9)


@pytest.mark.parametrize("name", builtin_scenarios())
def test_every_builtin_scenario_is_planned_and_verified(name):
    problem = load_scenario(name, channels=2 if name == "implant-fig8" else None)
    result = plan_rrt(problem, RRTSettings(seed=1, time_limit=120))
    assert [ribbon.status for ribbon in result.ribbons] == ["solved"] * len(problem.ribbons)
    report = verify_plan(problem, result.to_plan(problem))
    assert report.valid, report.violations[:3]


def test_same_seed_same_plan_other_seed_other_plan():
    problem = load_scenario("multi-ribbon")
    first, second, other = (plan_rrt(problem, RRTSettings(seed=seed, time_limit=120))
                            for seed in (4, 4, 5))
    text = [plan_to_json(result.to_plan(problem)) for result in (first, second, other)]
    assert text[0] == text[1]
    assert text[0] != text[2]


def test_unsolved_ribbon_is_a_status_not_an_exception():
    problem = load_scenario("two-walls")
    result = plan_rrt(problem, RRTSettings(seed=0, max_iterations=5))
    assert result.ribbons[0].status == "max_iterations"
    plan = result.to_plan(problem)
    assert plan.status == "failed" and plan.ribbons[0].reason
