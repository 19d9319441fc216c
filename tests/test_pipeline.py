"""The pipeline and the package face: what a user calls from Python."""

from __future__ import annotations

import logging

import numpy as np
import pytest

import ribbonplan
from ribbonplan import pipeline
from ribbonplan.planning.rrt import RRTSettings
from ribbonplan.status import FAILED, SOLVED
from ribbonplan.testing import plan_of, steps_to_entry, straight_steps
from ribbonplan.verifier import verify_plan


@pytest.fixture(scope="module")
def no_obstacle():
    return ribbonplan.load_scenario("no-obstacle")


def test_the_face_in_five_lines(no_obstacle, tmp_path):
    plan = ribbonplan.plan(no_obstacle, stage="rrt", seed=0)
    assert plan.status == SOLVED
    assert ribbonplan.verify(no_obstacle, plan).valid
    assert 0.0 < ribbonplan.coverage(no_obstacle, plan).fraction(21.0) <= 1.0
    dose = ribbonplan.plan_dose(no_obstacle, plan, prescription=5.0)  # no tumours: no time
    assert dose.dwells.prescription == 5.0 and len(dose.dwells.dwells) > 0
    assert dose.dwells.total_time == 0.0 and dose.statistics["all"]["points"] == 0
    report = ribbonplan.export(no_obstacle, plan, tmp_path / "out")
    assert (tmp_path / "out" / "implant_with_channels.stl").is_file() and report.channels == 3
    written = ribbonplan.write_plan(plan, tmp_path / "plan.json")
    assert ribbonplan.read_plan(written).status == SOLVED


def test_the_face_names_are_documented_and_unknown_names_fail():
    assert set(ribbonplan.__all__) >= {"load_scenario", "plan", "verify", "coverage", "export"}
    for name in ("plan", "verify", "coverage", "plan_dose", "export"):
        doc = getattr(ribbonplan, name).__doc__
        assert "mm" in doc or "millimetres" in doc  # units stated
    with pytest.raises(AttributeError, match="no attribute 'plna'"):
        ribbonplan.plna  # noqa: B018


def test_same_seed_same_plan(no_obstacle):
    first = pipeline.run(no_obstacle, stage="rrt", rrt=RRTSettings(seed=3))
    second = pipeline.run(no_obstacle, stage="rrt", rrt=RRTSettings(seed=3))
    assert first.sqp is None and first.rrt is not None
    for a, b in zip(first.plan.ribbons, second.plan.ribbons, strict=True):
        np.testing.assert_array_equal(a.steps, b.steps)
    assert first.stage_lines()[0].startswith("RRT ")


def test_straight_start_runs_no_rrt(no_obstacle):
    result = pipeline.run(no_obstacle, init="straight")
    assert result.rrt is None and result.sqp is not None
    assert result.plan.status == SOLVED and ribbonplan.verify(no_obstacle, result.plan).valid
    assert result.stage_lines()[0].startswith("SQP ")


def test_a_plan_the_optimizer_verified_is_not_verified_again(no_obstacle, monkeypatch):
    calls = []
    monkeypatch.setattr(pipeline, "verify_plan", lambda *a: calls.append(a) or None)
    result = pipeline.run(no_obstacle, rrt=RRTSettings(seed=0))
    assert result.sqp.valid is True and calls == []  # the optimizer's own check counts
    assert result.plan.status == SOLVED and verify_plan(no_obstacle, result.plan).valid


def test_unknown_stage_is_a_value_error(no_obstacle):
    with pytest.raises(ValueError, match="stage"):
        pipeline.run(no_obstacle, stage="everything")


def test_mark_failed_marks_a_broken_ribbon_with_its_rule(no_obstacle, caplog):
    spec = no_obstacle.ribbons[0]
    height = spec.start[2, 3] / -spec.start[2, 0]
    broken = plan_of(no_obstacle, [straight_steps(height, 2.05)])  # steps of 2.02 > max_step 2
    with caplog.at_level(logging.ERROR):
        marked = pipeline.mark_failed(no_obstacle, broken)
    assert marked.ribbons[0].status == FAILED
    assert marked.ribbons[0].reason.startswith("failed verification: rule 3")
    assert "planner bug" in caplog.text
    good = plan_of(no_obstacle, [steps_to_entry(no_obstacle, spec)])
    assert pipeline.mark_failed(no_obstacle, good) is good


def test_export_refuses_an_invalid_plan_and_writes_nothing(no_obstacle, tmp_path):
    spec = no_obstacle.ribbons[0]
    height = spec.start[2, 3] / -spec.start[2, 0]
    broken = plan_of(no_obstacle, [straight_steps(height, 2.05)])
    with pytest.raises(pipeline.InvalidPlanError) as raised:
        ribbonplan.export(no_obstacle, broken, tmp_path / "out")
    assert {v.rule for v in raised.value.report.violations} == {3}
    assert not (tmp_path / "out").exists()
