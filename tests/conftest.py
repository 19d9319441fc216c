"""Fixtures several test files share."""

from __future__ import annotations

import pytest

from ribbonplan.exporters import export_plan
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.limits import set_work_limits, work_limits
from ribbonplan.testing import implant_fig8_plan, plan_of, steps_to_entry


@pytest.fixture(scope="module")
def fig8():
    """implant-fig8 and its hand-built valid plan."""
    problem = load_scenario("implant-fig8")
    return problem, implant_fig8_plan(problem)


@pytest.fixture(scope="module")
def exported(fig8, tmp_path_factory):
    """The export of ``fig8`` with the scenario's (default) printing profile."""
    problem, plan = fig8
    return export_plan(problem, plan, tmp_path_factory.mktemp("export") / "fig8")


@pytest.fixture()
def limits():
    """Restores the work limits a test changes (yields :func:`set_work_limits`)."""
    before = work_limits()
    yield set_work_limits
    set_work_limits(**vars(before))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A folder with no-obstacle's scenario (``s.yaml``) and a valid plan of it (``p.json``)."""
    folder = tmp_path_factory.mktemp("files")
    scenario = folder / "s.yaml"
    scenario.write_text(resolve_scenario_path("no-obstacle").read_text())
    problem = load_scenario(scenario)
    plan = plan_of(problem, [steps_to_entry(problem, spec) for spec in problem.ribbons])
    write_plan(plan, folder / "p.json")
    return folder
