"""Property-based fuzzing of the scenario and plan readers (issue 18): random mutations of the
built-in scenarios and of plans of them, as data (a value replaced, a key dropped or added,
deep nesting...) or as bytes (truncated, not UTF-8...), never raise anything but the
package's own errors. ``benchmarks/fuzz.py`` is the long campaign through every command."""

from __future__ import annotations

import copy
import random

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ribbonplan.errors import InputError, RibbonplanError
from ribbonplan.io.builtin import builtin_scenarios
from ribbonplan.io.plan import check_plan_scenario, plan_to_dict, read_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.limits import set_work_limits, work_limits
from ribbonplan.testing import (
    HOSTILE_VALUES,
    implant_fig8_plan,
    mutate_data,
    mutated_file_bytes,
    plan_of,
    steps_to_entry,
)
from ribbonplan.verifier import verify_plan

#: Built-in scenarios whose valid mutations load in well under 0.1 s.
FAST = [name for name in builtin_scenarios() if not name.startswith(("implant", "design"))]
FUZZ = settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def plans():
    """(problem, plan data) of no-obstacle, multi-ribbon and implant-fig8."""
    found = {}
    for name in ("no-obstacle", "multi-ribbon"):
        problem = load_scenario(name)
        plan = plan_of(problem, [steps_to_entry(problem, s) for s in problem.ribbons])
        found[name] = problem, plan_to_dict(plan)
    problem = load_scenario("implant-fig8")
    found["implant-fig8"] = problem, plan_to_dict(implant_fig8_plan(problem))
    return found


@pytest.fixture()
def small_sweeps():
    """A low sweep limit, so that a mutated plan verifies in well under a second."""
    before = work_limits()
    set_work_limits(sweep_samples=20000)
    yield
    set_work_limits(**vars(before))


def write_mutated(path, data, rng) -> None:
    """Mutated ``data`` as ``path`` (YAML or JSON by its suffix), sometimes byte-damaged."""
    path.write_bytes(mutated_file_bytes(data, path.suffix, rng))


@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    name=st.sampled_from(FAST),
    suffix=st.sampled_from([".yaml", ".json"]),
)
def test_mutated_scenarios_give_only_our_errors(tmp_path, seed, name, suffix):
    rng = random.Random(seed)
    data = yaml.safe_load(resolve_scenario_path(name).read_text())
    path = tmp_path / f"scenario{suffix}"
    write_mutated(path, data, rng)
    try:
        load_scenario(path)
    except RibbonplanError as error:
        assert isinstance(error, InputError) and error.problem  # names what is wrong


@FUZZ
@given(
    seed=st.integers(0, 2**32 - 1),
    name=st.sampled_from(["no-obstacle", "multi-ribbon", "implant-fig8"]),
)
def test_mutated_plans_give_only_our_errors(tmp_path, plans, small_sweeps, seed, name):
    rng = random.Random(seed)
    problem, data = plans[name]
    path = tmp_path / "plan.json"
    write_mutated(path, data, rng)
    try:
        plan = read_plan(path)
        check_plan_scenario(plan, problem.name)
        if name != "implant-fig8":  # its verification takes 0.2 s or more
            verify_plan(problem, plan)
    except RibbonplanError as error:
        assert isinstance(error, InputError) and error.problem


def test_mutations_never_change_the_hostile_values_they_insert():
    before = copy.deepcopy(HOSTILE_VALUES)
    rng = random.Random(0)
    for _ in range(3000):  # a call's later mutations may edit inside what its first inserted
        mutate_data({"a": [1, {"b": 2.0}], "c": "x"}, rng)
    assert before == HOSTILE_VALUES
