"""The printing profile: printability of a scenario up front, walls measured at export, and
the export's refusal of walls thinner than the profile allows."""

from __future__ import annotations

import csv
import itertools
import subprocess
import sys

import numpy as np
import pytest
import trimesh
import yaml

from ribbonplan.cli import main
from ribbonplan.errors import ScenarioError
from ribbonplan.exporters import ExportOptions, ThinWallError, export_plan
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.printing import printability_problems, profile_with
from ribbonplan.schema import Printing

RIBBONPLAN = [sys.executable, "-m", "ribbonplan.cli"]


def scenario_file(tmp_path, name: str, printing: dict) -> str:
    data = yaml.safe_load(resolve_scenario_path(name).read_text())
    data["printing"] = printing
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_defaults_are_the_contracts():
    assert Printing() == Printing(catheter=1.65, lumen=1.75, min_wall=0.6)
    assert load_scenario("implant-fig8").scenario.printing == Printing()


def test_every_built_in_scenario_is_printable_with_the_defaults():
    for name in ("implant-fig8", "implant-crowded", "two-walls", "multi-ribbon", "homotopy"):
        assert printability_problems(load_scenario(name).scenario) == [], name


def test_each_bound_names_its_numbers():
    scenario = load_scenario("multi-ribbon").scenario  # pitch 2.5, thickness 2.5, clearance 0.5
    lines = printability_problems(scenario, Printing(catheter=2.0, lumen=2.2, min_wall=0.6))
    assert lines == [
        "the wall between the channels of a ribbon is at most pitch 2.5 - lumen 2.2 = 0.3 mm, "
        "less than min_wall 0.6 mm"
    ]
    lines = printability_problems(scenario, Printing(catheter=1.0, lumen=1.0, min_wall=1.6))
    assert [line.split(" is at most")[0] for line in lines] == [
        "the wall between the channels of a ribbon",  # 2.5 - 1 = 1.5
        "the wall to the outer surface",  # 0.5 + 1.5 / 2 = 1.25
    ]
    thick = Printing(catheter=1.0, lumen=1.0, min_wall=3.5)  # 0.5 + 2.5 - 1 = 2 < 3.5
    assert any("between ribbons" in line for line in printability_problems(scenario, thick))


def test_profile_errors_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="narrower than the catheter"):
        profile_with(Printing(), lumen=1.5)
    with pytest.raises(ScenarioError, match="printing"):
        load_scenario(scenario_file(tmp_path, "two-walls", {"lumen": 1.0}))
    with pytest.raises(ScenarioError, match="printing"):
        load_scenario(scenario_file(tmp_path, "two-walls", {"nozzle": 0.4}))


def test_inspect_and_plan_warn_up_front_in_one_line(tmp_path):
    path = scenario_file(tmp_path, "two-walls", {"catheter": 2.0, "lumen": 2.2})
    inspect = subprocess.run([*RIBBONPLAN, "inspect", path], capture_output=True, text=True)
    assert inspect.returncode == 0
    (line,) = [x for x in inspect.stderr.splitlines() if x]
    assert line.startswith("warning: not printable: the wall between the channels of a ribbon")
    assert "pitch 2.5 - lumen 2.2 = 0.3 mm" in line
    out = str(tmp_path / "p.json")
    plan = subprocess.run(
        [*RIBBONPLAN, "plan", path, "--stage", "rrt", "--out", out],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert plan.returncode == 0 and line in plan.stderr.splitlines()


def test_the_default_export_is_printable(exported):
    walls = exported.walls
    assert exported.printing == Printing()
    assert walls.between_lumens >= 0.6 and walls.to_outside >= 0.6
    assert walls.below(0.6) == ()
    # Every neighbouring pair of each ribbon is listed (30 for 6 ribbons of 6 channels).
    pairs = [w for w in walls.thin if w.second is not None]
    assert len(pairs) >= 30 and all(w.thickness >= 0.6 for w in walls.thin)
    assert [w.thickness for w in walls.thin] == sorted(w.thickness for w in walls.thin)


def test_walls_agree_with_an_independent_trimesh_measure(exported):
    """The lumens as trimesh reads them back: the least distance from one lumen's vertices to
    another lumen's surface bounds that wall from above; the export's figure (a lower bound)
    is below it, and close."""
    lumens = trimesh.load_mesh(exported.path("channels.stl")).split(only_watertight=True)
    centres = np.array([body.centroid for body in lumens])
    least = np.inf
    for i, j in itertools.combinations(range(len(lumens)), 2):
        if np.linalg.norm(centres[i] - centres[j]) > 6.0:
            continue
        _, distance, _ = trimesh.proximity.closest_point(lumens[j], lumens[i].vertices)
        least = min(least, float(distance.min()))
    assert len(lumens) == 36
    assert exported.walls.between_lumens - 1e-3 <= least <= exported.walls.between_lumens + 0.05
    assert least >= 0.6


def test_a_thin_wall_is_refused_and_nothing_is_written(fig8, tmp_path):
    problem, plan = fig8
    with pytest.raises(ThinWallError, match=r"between ch\d\d \(t\w+\[\d\]\) and ch\d\d") as e:
        export_plan(
            problem,
            plan,
            tmp_path / "thin",
            ExportOptions(printing=Printing(catheter=2.0, lumen=2.0)),
        )
    assert "0.483 mm, less than min_wall 0.6 mm" in str(e.value) and len(e.value.walls) == 30
    assert not (tmp_path / "thin").exists()
    report = export_plan(
        problem,
        plan,
        tmp_path / "thin",
        ExportOptions(printing=Printing(lumen=2.0), allow_thin_walls=True),
    )
    assert len(report.walls.below(0.6)) == 30 and report.path("implant_with_channels.stl").exists()


def test_export_command_exit_codes_for_walls(fig8, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # rich's tables on one line each
    plan = fig8[1]
    path = str(write_plan(plan, tmp_path / "plan.json"))
    out = tmp_path / "out"
    assert main(["export", "implant-fig8", path, "--out", str(out), "--lumen", "2.0"]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "less than min_wall 0.6 mm" in err[0] and not out.exists()
    args = [
        "export",
        "implant-fig8",
        path,
        "--out",
        str(out),
        "--lumen",
        "1.6",
        "--catheter",
        "1.6",
        "--min-wall",
        "0.5",
    ]
    assert main(args) == 0
    assert "lumen 1.6 mm for a 1.6 mm catheter, min wall 0.5 mm" in capsys.readouterr().out
    assert main(["export", "implant-fig8", path, "--out", str(out), "--lumen", "1.5"]) == 1
    assert "--lumen: lumen 1.5 mm is narrower than the catheter" in capsys.readouterr().err


def test_export_command_transfer_tube(fig8, tmp_path, capsys):
    path = str(write_plan(fig8[1], tmp_path / "plan.json"))
    out = tmp_path / "out"
    assert main(["export", "implant-fig8", path, "--out", str(out), "--transfer-tube", "1000"]) == 0
    capsys.readouterr()
    with (out / "channels.csv").open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    for row in rows:
        inner = float(row["length_mm"]) + 1000.0
        assert float(row["inner_length_mm"]) == pytest.approx(inner, abs=2e-4)
        effective = inner - float(row["first_dwell_from_tip_mm"])
        assert float(row["effective_length_mm"]) == pytest.approx(effective, abs=2e-4)
    for bad in ("-1", "nan", "inf"):
        again = tmp_path / f"bad{bad}"
        args = ["export", "implant-fig8", path, "--out", str(again), f"--transfer-tube={bad}"]
        assert main(args) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--transfer-tube" in err[0] and not again.exists()
