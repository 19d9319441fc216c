"""``ribbonplan design``: the designs of design-fig8 and design-oar checked from their files
alone (the verifier and an independent dose calculation), their independence of the workers
(a Dask LocalCluster included), and every refusal of the design block."""

from __future__ import annotations

import contextlib
import copy
import io
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from ribbonplan.cli import main
from ribbonplan.design import DesignOptions, design
from ribbonplan.design.rounds import dosed
from ribbonplan.dose.statistics import d2cc
from ribbonplan.evaluation.dose import DoseOptions
from ribbonplan.evaluation.structures import organ_points
from ribbonplan.geometry.inside import grid_points_inside
from ribbonplan.io.plan import plan_to_dict, read_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED
from ribbonplan.testing import implant_fig8_plan
from ribbonplan.verifier import verify_plan

from .independent_dose import dose_from_file
from .test_dose_clinic import normal_tissue_cc

OPTIONS = ["--time-limit", "10", "-q"]


def run_design(scenario, out, *extra) -> tuple[int, str]:
    """``ribbonplan design``: (exit code, stderr)."""
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors), contextlib.redirect_stdout(io.StringIO()):
        code = main(["design", str(scenario), "--out", str(out), *OPTIONS, *extra])
    return code, errors.getvalue()


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """``ribbonplan design`` of design-fig8 and design-oar: their output folders."""
    folders = {}
    for name in ("design-fig8", "design-oar"):
        out = tmp_path_factory.mktemp(name) / "out"
        code, errors = run_design(name, out)
        assert code == 0, errors
        folders[name] = out
    return folders


@pytest.mark.parametrize("name", ["design-fig8", "design-oar"])
def test_a_design_passes_an_independent_check(designed, name):
    problem = check_design_folder(designed[name], name)
    if name == "design-fig8":
        assert normal_tissue_cc(problem, designed[name] / "dose" / "dwells.json", 7.0) <= 70.0


def check_design_folder(out: Path, name: str) -> Problem:
    """The design ``ribbonplan design`` wrote to ``out`` for the scenario ``name``, checked
    from its files alone: its plan verified and solved, every ribbon loaded, V100 >= 95 % at
    7 Gy and every organ's D2cc within its limit by an independent dose; its problem."""
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{name}-design.yaml", f"{name}-design.plan.json", "dose", "design.json"]
    )
    problem = load_scenario(out / f"{name}-design.yaml")  # an ordinary scenario
    plan = read_plan(out / f"{name}-design.plan.json")
    assert problem.scenario.design is None and problem.ribbons
    assert verify_plan(problem, plan).valid
    assert all(ribbon.status == SOLVED for ribbon in plan.ribbons)
    dwells = out / "dose" / "dwells.json"
    document = json.loads(dwells.read_text())
    loaded = {d["ribbon"] for d in document["dwells"] if d["time"] > 0}
    assert loaded == {spec.name for spec in problem.ribbons}  # every ribbon carries time
    points = np.vstack([grid_points_inside(t.mesh, 1.0) for t in problem.tumors])
    assert np.mean(dose_from_file(dwells, points) >= 7.0 * (1 - 1e-9)) >= 0.95
    for organ in organ_points(problem):
        assert d2cc(dose_from_file(dwells, organ.points), organ.spacing) <= organ.organ.d2cc
    report = json.loads((out / "design.json").read_text())
    assert report["candidates"] and report["rounds"][report["kept_round"]]["ribbons"]
    return problem


def test_the_design_does_not_depend_on_the_workers(designed):
    distributed = pytest.importorskip("dask.distributed")
    problem = load_scenario("design-fig8")
    expected = json.loads((designed["design-fig8"] / "design-fig8-design.plan.json").read_text())
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        result = design(problem, DesignOptions(time_limit=10, scheduler=cluster.scheduler_address))
    assert json.loads(json.dumps(plan_to_dict(result.plan))) == expected


def test_a_round_that_routes_no_ribbon_leaves_no_design():
    problem = load_scenario("implant-fig8")
    plan = implant_fig8_plan(problem)
    log: dict = {}
    names = {spec.name for spec in problem.ribbons}
    assert dosed(problem, plan, names, DoseOptions(), log) is None
    assert log["unloaded"] == []


def _scenario(tmp_path, change, base: str = "design-fig8") -> str:
    """The built-in ``base`` with ``change`` applied to its data, as a file."""
    data = yaml.safe_load(resolve_scenario_path(base).read_text())
    data = copy.deepcopy(data)
    change(data)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def change(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return change


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (_set("design", "channels", [0, 3]), "design.channels"),
        (_set("design", "channels", [4, 2]), "design: channels [4, 2]"),
        (_set("design", "max_ribbons", 0), "design.max_ribbons"),
        (_set("design", "dwell_length", 0), "design.dwell_length"),
        (_set("design", "dwell_length", 500.0), "design.dwell_length: 500 mm is longer"),
        (_set("design", "prescription", -7.0), "design.prescription"),
        (_set("design", "prescription", "seven"), "design.prescription"),
        (_set("design", "air_kerma", -1.0), "design.air_kerma"),
        (_set("design", "source", "nope"), "design.source: unknown source"),
        (_set("tumors", []), "tumors: a design needs at least one tumour"),
        (_set("tumors", [{"sphere": {"center": [0, 90, 40], "radius": 5}}]), "tumors[0]: no dwell"),
        (
            _set(
                "organs",
                [
                    {
                        "name": "rectum",
                        "shape": {"sphere": {"center": [26.5, -17.9, 45], "radius": 5}},
                        "d2cc": 5.0,
                    }
                ],
            ),
            "organs[0] (rectum): overlaps tumors[1]",
        ),
    ],
)
def test_bad_design_input_is_one_line(tmp_path, change, field):
    out = tmp_path / "out"
    code, errors = run_design(_scenario(tmp_path, change), out)
    assert code == 1 and field in errors and errors.count("\n") == 1, errors
    assert not out.exists()


def test_plan_refuses_a_design_scenario_and_a_scenario_needs_one_or_the_other(tmp_path, capsys):
    assert main(["plan", "design-fig8", "--out", str(tmp_path / "p.json")]) == 1
    error = capsys.readouterr().err
    assert "ribbons: the scenario has none, only a design block: ribbonplan design" in error
    both = _scenario(
        tmp_path,
        lambda d: d.update(
            load_scenario("implant-fig8").scenario.model_dump(mode="json", include={"ribbons"})
        ),
    )
    assert main(["inspect", both]) == 1
    assert "has both ribbons and a design block" in capsys.readouterr().err
    neither = _scenario(tmp_path, lambda d: d.pop("design"))
    assert main(["inspect", neither]) == 1
    assert "needs ribbons, or a design block" in capsys.readouterr().err


def test_a_design_that_cannot_keep_the_limits_is_refused(tmp_path):
    tight = _scenario(tmp_path, _set("organs", 0, "d2cc", 1.0), "design-oar")
    out = tmp_path / "out"
    code, errors = run_design(tight, out)
    assert code == 6 and "rectum D2cc <= 1 Gy" in errors and "V100 at" in errors
    assert "below --min-v100 95%" in errors and "--allow-missed-limits writes" in errors
    assert not out.exists()


@pytest.mark.parametrize(
    "option, value, error",
    [
        ("--min-v100", "1.5", "--min-v100: must be a number from 0 to 1"),
        ("--min-v100", "-0.1", "--min-v100: must be a number from 0 to 1"),
        ("--min-v100", "nan", "--min-v100: must be a finite number"),
        ("--seed", "-5", "options: seed must be an int >= 0, got -5"),  # was a traceback
    ],
)
def test_bad_options_are_refused_before_any_work(tmp_path, option, value, error):
    out = tmp_path / "out"
    code, errors = run_design("design-oar", out, option, value)
    assert code == 1 and errors.count("\n") == 1, errors
    assert errors.startswith(f"ribbonplan design: error: {error}")
    assert not out.exists()
