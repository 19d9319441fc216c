"""Coverage: dwell points, tumour points and covered fractions on hand-computable cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from ribbonplan.evaluation.coverage import coverage, dwell_points, tumour_points
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from tests.plans import plan_of, steps_to_entry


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
    from dataclasses import replace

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
    assert len(points) == pytest.approx(3 * 4 / 3 * math.pi * 9**3, rel=0.02)


def test_hand_computed_coverage(problem):
    plan = plan_of(problem, [steps_to_entry(problem, problem.ribbons[0])])
    result = coverage(problem, plan)
    assert result.tumour_points == 8 and result.dwell_points == 6
    # The farthest tumour point (1, 1, 70) is nearest to (0, 0, 82.5).
    assert result.eps_100 == pytest.approx(math.sqrt(1 + 1 + 12.5**2))
    # The z = 71 layer lies within 11.6 mm, the z = 70 layer beyond 12.
    np.testing.assert_allclose(result.fraction([11.4, 12.0, 13.0]), [0.0, 0.5, 1.0])


def test_failed_ribbons_cover_nothing(problem):
    from dataclasses import replace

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
