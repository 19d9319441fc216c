"""Hostile input and faults (issue 18): every case ends in one line on stderr and exit 1, or
in a correct result; no traceback, no unbounded work, nothing lost or written in the wrong
place. Each test is one case of the issue, numbered as there."""

from __future__ import annotations

import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from ribbonplan.cli import main
from ribbonplan.dose.grid import grid_axes
from ribbonplan.errors import OutputError, ScenarioError, WorkLimitError
from ribbonplan.io.files import check_output_path, staged_directory, write_atomically
from ribbonplan.io.plan import plan_to_dict, read_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.limits import MAX_NESTING, work_limits
from ribbonplan.planning.sqp import optimize
from ribbonplan.status import NOT_RUN

from .commands import one_error


def plan_data(files: Path) -> dict:
    return json.loads((files / "p.json").read_text())


def scenario_data() -> dict:
    return yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())


# ----------------------------------------------------------- 1. tracebacks on input

ENCODINGS = {
    "binary": b"\x00\x01\x02\xff" * 64,
    "utf-16": "format: x\n".encode("utf-16"),
    "latin-1": "name: caf\xe9\n".encode("latin-1"),
}


@pytest.mark.parametrize("kind", ENCODINGS)
def test_non_utf8_scenario_and_plan(files, tmp_path, capsys, kind):
    scenario, plan = tmp_path / "bad.yaml", tmp_path / "bad.json"
    scenario.write_bytes(ENCODINGS[kind])
    plan.write_bytes(ENCODINGS[kind])
    line = one_error(capsys, "inspect", scenario)
    assert str(scenario) in line and ("UTF" in line or "binary" in line)
    line = one_error(capsys, "verify", files / "s.yaml", plan)
    assert str(plan) in line and ("UTF" in line or "binary" in line)


@pytest.mark.parametrize(
    ("name", "text"),
    [("deep.json", "[" * 100000), ("deep.yaml", "[" * 100000), ("nest.json", "[" * 40 + "]" * 40)],
)
def test_deep_nesting(files, tmp_path, capsys, name, text):
    path = tmp_path / name
    path.write_text(text)
    assert "nested" in one_error(capsys, "inspect", path)
    if name.endswith(".json"):
        assert "nested" in one_error(capsys, "verify", files / "s.yaml", path)


def test_huge_pose_value_names_the_field(files, tmp_path, capsys):
    data = plan_data(files)
    data["ribbons"][0]["poses"][2][3] = 1e308
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(data))
    for command in ("verify", "export"):
        extra = ["--out", tmp_path / "out"] if command == "export" else []
        line = one_error(capsys, command, files / "s.yaml", path, *extra)
        assert "ribbons[0] (r1).poses[2][3]" in line and "1e+308" in line
    assert not (tmp_path / "out").exists()


def mesh_scenario(folder: Path, mesh_path: str) -> Path:
    """no-obstacle with its implant given as the mesh ``mesh_path``."""
    data = scenario_data()
    data["implant"] = {"mesh": {"path": mesh_path}}
    path = folder / "mesh.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_mesh_path_symlink_loop_folder_and_missing(tmp_path, capsys):
    (tmp_path / "a.stl").symlink_to(tmp_path / "b.stl")
    (tmp_path / "b.stl").symlink_to(tmp_path / "a.stl")
    (tmp_path / "folder.stl").mkdir()
    for name, problem in (
        ("a.stl", "symbolic links"),
        ("folder.stl", "is a folder"),
        ("none.stl", "does not exist"),
    ):
        line = one_error(capsys, "inspect", mesh_scenario(tmp_path, name))
        assert "implant.mesh.path" in line and name in line and problem in line


def test_tiny_lumen(files, tmp_path, capsys):
    line = one_error(
        capsys,
        "export",
        files / "s.yaml",
        files / "p.json",
        "--out",
        tmp_path,
        "--lumen",
        "1e-6",
        "--catheter",
        "1e-6",
    )
    assert line.startswith("ribbonplan export: error: --catheter") and "0.1" in line


def test_names_with_line_breaks_stay_on_one_line(tmp_path, capsys):
    data = scenario_data()
    data["ribbons"][0]["name"] = "r1\nsecond line"
    data["ribbons"][0]["channels"] = 0
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert "r1\\nsecond line" in one_error(capsys, "inspect", path)


# ----------------------------------------------------------- 2. unbounded work


def test_wild_delta_is_swept_cheaply(files, tmp_path, capsys):
    data = plan_data(files)
    data["delta"] = 1000.0  # every step 1000 times longer: breaks rule 3
    path = tmp_path / "wild.json"
    path.write_text(json.dumps(data))
    assert main(["verify", str(files / "s.yaml"), str(path), "--json"]) == 3
    report = json.loads(capsys.readouterr().out)
    assert any(v["rule"] == 3 for v in report["violations"])


def test_sweep_limit_names_its_option(files, capsys):
    line = one_error(
        capsys, "verify", files / "s.yaml", files / "p.json", "--max-sweep-samples", "100"
    )
    assert str(files / "p.json") in line and "--max-sweep-samples" in line
    assert main(["verify", str(files / "s.yaml"), str(files / "p.json")]) == 0
    assert work_limits().sweep_samples > 100  # the option lasts for one command


def test_fine_coverage_grid_is_refused_before_allocation(files, tmp_path, capsys):
    data = scenario_data()
    data["tumors"] = [{"sphere": {"center": [0, 0, 50], "radius": 5}}]
    data["coverage"] = {"grid": 0.001}
    path = tmp_path / "fine.yaml"
    path.write_text(yaml.safe_dump(data))
    line = one_error(capsys, "coverage", path, files / "p.json")
    assert f"{path}: coverage.grid" in line and "--max-grid-points" in line
    line = one_error(capsys, "dose", path, files / "p.json", "--out", tmp_path / "dose")
    assert "coverage.grid" in line and not (tmp_path / "dose").exists()
    with warnings.catch_warnings(), pytest.raises(WorkLimitError, match="needs about inf"):
        warnings.simplefilter("error")  # numpy warned of the overflow, a second stderr line
        grid_axes([[-50, -50, 0], [50, 50, 100]], 1e-300)  # dicom --dwells' dose grid


def test_a_huge_sphere_is_refused_before_it_is_meshed(tmp_path, capsys):
    # A 2 m tumour sphere took 20 s and 2.7 GB to mesh within the tessellation tolerance;
    # one of 10^6 mm (a number every reader takes) would have needed 1.3 x 10^9 triangles.
    data = yaml.safe_load(resolve_scenario_path("implant-fig8").read_text())
    data["tumors"][0]["sphere"]["radius"] = 1e6
    path = tmp_path / "huge.yaml"
    path.write_text(yaml.safe_dump(data))
    line = one_error(capsys, "inspect", path)
    assert f"{path}: tumors[0].sphere.radius: needs about 1.34e+09 triangles" in line
    assert line.endswith("raise the limit with --max-mesh-triangles N")
    line = one_error(capsys, "inspect", "implant-fig8", "--max-mesh-triangles", "1000")
    assert "implant.union[1].sphere.radius: needs about 2.05e+04 triangles" in line
    assert main(["inspect", "implant-fig8"]) == 0  # the option lasts for one command


def test_dose_grid_and_dwell_limits(files, tmp_path, capsys, limits):
    from ribbonplan.dose.dwells import candidate_positions
    from ribbonplan.dose.grid import grid_axes
    from ribbonplan.errors import WorkLimitError

    with pytest.raises(WorkLimitError, match=r"raise the work limit grid_points$"):
        grid_axes([[0, 0, 0], [100, 100, 100]], 0.01)
    line = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 20.0]])
    with pytest.raises(WorkLimitError, match=r"^step: needs about"):
        candidate_positions(line, 2.5, 15.0, 1e-9)
    limits(dwells=3)
    with pytest.raises(WorkLimitError, match=r"raise the work limit dwells$"):
        candidate_positions(line, 2.5, 15.0, 2.5)


# ----------------------------------------------------------- 3. data safety, output places


def test_output_that_is_an_input_is_refused(files, capsys):
    scenario, plan = files / "s.yaml", files / "p.json"
    before = scenario.read_bytes(), plan.read_bytes()
    assert "input" in one_error(capsys, "plan", scenario, "--out", scenario)
    assert "--html" in one_error(capsys, "view", scenario, plan, "--html", scenario)
    assert "--png" in one_error(capsys, "view", scenario, plan, "--png", plan)
    link = files / "link.yaml"
    link.unlink(missing_ok=True)
    link.symlink_to(scenario)
    assert "input" in one_error(capsys, "plan", scenario, "--out", link)
    link.unlink()
    assert (scenario.read_bytes(), plan.read_bytes()) == before


def test_export_never_replaces_a_user_folder_by_a_file(files, tmp_path, capsys):
    out = tmp_path / "out"
    (out / "view.png").mkdir(parents=True)
    (out / "view.png" / "mine.txt").write_text("keep")
    line = one_error(capsys, "export", files / "s.yaml", files / "p.json", "--out", out)
    assert "view.png" in line and "folder" in line
    assert (out / "view.png" / "mine.txt").read_text() == "keep"
    assert sorted(p.name for p in out.iterdir()) == ["view.png"]


def test_staging_folder_kind_clash_moves_nothing(tmp_path):
    out = tmp_path / "out"
    (out / "b").mkdir(parents=True)
    with pytest.raises(OutputError, match="is a folder"), staged_directory(out) as staging:
        (staging / "a").write_text("new")
        (staging / "b").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["b"]


def test_an_owned_entry_not_written_again_is_removed(tmp_path):
    out = tmp_path / "out"
    with staged_directory(out, owned=["a", "b", "c/"]) as staging:
        for name in ("a", "b"):
            (staging / name).write_text("first")
        (staging / "c").mkdir()
    (out / "mine.txt").write_text("keep")
    with staged_directory(out, owned=["a", "b", "c/"]) as staging:
        (staging / "a").write_text("second")  # b and c/ are an earlier run's: not mixed in
    assert sorted(p.name for p in out.iterdir()) == ["a", "mine.txt"]
    assert (out / "a").read_text() == "second"


def test_stale_staging_of_a_killed_run_is_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = 2**22 + 12345  # above Linux's default pid_max: no such process
    (out / f"..staging-{dead}-abc").mkdir()
    (tmp_path / f".out.staging-{dead}-def").mkdir()
    (tmp_path / f".p.json.staging-{dead}-ghi").mkdir()
    alive = tmp_path / f".out.staging-{os.getppid()}-xyz"
    alive.mkdir()
    with staged_directory(out) as staging:
        assert staging.parent == out  # inside the existing folder: one filesystem
        (staging / "a").write_text("x")
    write_atomically(tmp_path / "p.json", lambda p: p.write_text("{}"))
    assert sorted(p.name for p in out.iterdir()) == ["a"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [alive.name, "out", "p.json"]


def test_output_kind_and_place(files, tmp_path, capsys):
    scenario, plan = files / "s.yaml", files / "p.json"
    folder, afile = tmp_path / "folder", tmp_path / "file"
    folder.mkdir()
    afile.write_text("x")
    assert "is a folder" in one_error(capsys, "plan", scenario, "--out", folder)
    assert "is a file" in one_error(capsys, "export", scenario, plan, "--out", afile)
    assert "is a file" in one_error(capsys, "plan", scenario, "--out", afile / "p.json")
    assert afile.read_text() == "x" and list(folder.iterdir()) == []


def test_a_name_too_long_for_the_file_system_is_one_line(files, tmp_path, capsys):
    # The checks of the output path ran into the file system's ENAMETOOLONG: a traceback.
    long = tmp_path / f"{'y' * 300}.json"
    line = one_error(capsys, "plan", files / "s.yaml", "--out", long)
    assert line == "ribbonplan plan: error: --out: cannot be checked: File name too long"
    line = one_error(capsys, "export", files / "s.yaml", files / "p.json", "--out", long)
    assert line.endswith("--out: cannot be checked: File name too long")
    assert list(tmp_path.iterdir()) == []


def test_unwritable_place(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("running as root: permissions are not enforced")
        with pytest.raises(OutputError, match="permission denied"):
            check_output_path(folder / "p.json", "--out")
    finally:
        folder.chmod(0o700)


# ----------------------------------------------------------- 4. misleading messages


def test_stl_with_latin1_name_and_garbage_stl(tmp_path, capsys):
    box = trimesh.creation.box(extents=[60, 60, 100])
    box.apply_translation([0, 0, 50])
    text = trimesh.exchange.stl.export_stl_ascii(box).replace("solid", "solid caf\xe9", 1)
    (tmp_path / "latin.stl").write_bytes(text.encode("latin-1"))
    assert main(["inspect", str(mesh_scenario(tmp_path, "latin.stl"))]) == 0
    capsys.readouterr()
    (tmp_path / "junk.stl").write_bytes(b"solid \xe9\nfacet normal nonsense\n" * 20)
    line = one_error(capsys, "inspect", mesh_scenario(tmp_path, "junk.stl"))
    assert "junk.stl" in line and "No module named" not in line


@pytest.mark.parametrize(
    ("second", "what"),
    [([20, 0, 50], "overlapping"), ([0, 0, 50], "nested"), ([200, 0, 50], "apart")],
)
def test_several_shells_in_one_mesh_are_refused(tmp_path, capsys, second, what):
    outer = trimesh.creation.box(extents=[60, 60, 100])
    outer.apply_translation([0, 0, 50])
    inner = trimesh.creation.box(extents=[20, 20, 20])
    inner.apply_translation(second)
    trimesh.util.concatenate([outer, inner]).export(tmp_path / "two.stl")
    line = one_error(capsys, "inspect", mesh_scenario(tmp_path, "two.stl"))
    assert "2 separate closed surfaces" in line, what


def test_sqp_with_nothing_to_optimize_says_so():
    problem = load_scenario("no-obstacle")
    result = optimize(problem, [None] * len(problem.ribbons))
    assert result.status == NOT_RUN and result.converged is False
    assert "not run" in result.messages[0]


# ----------------------------------------------------------- 5. plan consistency


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda d: d.update(status="yes"), "status"),
        (lambda d: d.update(status="failed"), "status"),
        (lambda d: d.update(scenario="implant-fig8"), "scenario"),
        (lambda d: d["ribbons"][0].update(channels=5), "ribbons[0] (r1)"),
        (lambda d: d["ribbons"][0].update(name="other"), "ribbons"),
    ],
)
def test_plan_must_belong_to_the_scenario(files, tmp_path, capsys, change, field):
    data = plan_data(files)
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    commands = [
        ["coverage"],
        ["view", "--html", tmp_path / "v.html"],
        ["dose", "--out", tmp_path / "dose"],
    ]
    if field in ("status", "scenario"):  # verify and export check the ribbons as rule 0
        commands += [["verify"], ["export", "--out", tmp_path / "out"]]
    for command, *options in commands:
        line = one_error(capsys, command, files / "s.yaml", path, *options)
        assert f"{path}: {field}" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_plan_status_failed_beside_a_solved_ribbon_is_refused(files, tmp_path):
    data = plan_data(files)
    data["status"] = "failed"
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    with pytest.raises(Exception, match="its ribbons make the plan 'solved'"):
        read_plan(path)


def test_number_as_string_and_infinite_time_limit(files, tmp_path, capsys):
    data = scenario_data()
    data["clearance"] = "0.5"
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert "clearance: must be a number, got '0.5'" in one_error(capsys, "inspect", path)
    line = one_error(
        capsys, "plan", files / "s.yaml", "--out", tmp_path / "p.json", "--time-limit", "inf"
    )
    assert "--time-limit" in line and not (tmp_path / "p.json").exists()


def test_coverage_without_tumour_points_is_undefined(files, capsys):
    assert main(["coverage", str(files / "s.yaml"), str(files / "p.json"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["tumour_points"] == 0 and result["coverage"][0]["fraction"] is None


# ----------------------------------------------------------- 6. inside-out meshes


def test_inside_out_implant_is_repaired_with_a_warning_everywhere(files, tmp_path, caplog):
    box = trimesh.creation.box(extents=[60, 60, 100])
    box.apply_translation([0, 0, 50])
    box.export(tmp_path / "right.stl")
    box.invert()
    box.export(tmp_path / "inverted.stl")
    right = load_scenario(mesh_scenario(tmp_path, "right.stl"))
    with caplog.at_level(logging.WARNING, logger="ribbonplan"):
        inverted = load_scenario(mesh_scenario(tmp_path, "inverted.stl"))
    assert "inside out" in caplog.text and "inverted.stl" in caplog.text
    assert inverted.implant.mesh.volume == pytest.approx(right.implant.mesh.volume)
    assert inverted.implant.mesh.volume == pytest.approx(60 * 60 * 100)
    plan = read_plan(files / "p.json")
    from ribbonplan.pipeline import coverage, verify

    assert verify(inverted, plan).valid and verify(right, plan).valid
    probes = np.array([[0, 0, 50], [0, 0, 150], [29, 29, 1]], float)
    assert (inverted.implant.mesh.contains(probes) == [True, False, True]).all()
    assert coverage(inverted, plan).dwell_points == coverage(right, plan).dwell_points


def test_inconsistently_oriented_mesh_is_refused(tmp_path, capsys):
    box = trimesh.creation.box(extents=[60, 60, 100])
    box.apply_translation([0, 0, 50])
    faces = box.faces.copy()
    faces[0] = faces[0][::-1]
    trimesh.Trimesh(box.vertices, faces, process=False).export(tmp_path / "flip.stl")
    line = one_error(capsys, "inspect", mesh_scenario(tmp_path, "flip.stl"))
    assert "flip.stl" in line and "oriented" in line


# ----------------------------------------------------------- the guarded read path


def test_guarded_read_limits(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    anchors = "a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, "
        f"*a{i - 1}, *a{i - 1}, *a{i - 1}]\n"
        for i in range(1, 10)
    )
    path.write_text(anchors)
    assert "expands to more than" in one_error(capsys, "inspect", path)
    path.write_text("when: 2001-02-30\n")
    assert "not valid YAML" in one_error(capsys, "inspect", path)
    path.write_text("date: 2001-02-03\n")
    assert "holds a date" in one_error(capsys, "inspect", path)
    path.write_text("x: " + "[" * (MAX_NESTING + 1) + "]" * (MAX_NESTING + 1) + "\n")
    assert f"nested more than {MAX_NESTING}" in one_error(capsys, "inspect", path)
    path.write_text("{1: 2}\n")
    assert "not a string" in one_error(capsys, "inspect", path)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert "not a regular file" in one_error(capsys, "inspect", fifo)


def test_dwell_file_uses_the_guarded_path(tmp_path):
    from ribbonplan.dose.dwells import read_dwell_plan
    from ribbonplan.errors import InputError

    path = tmp_path / "dwells.json"
    path.write_text('{"format": "ribbonplan/dwell-1", "air_kerma_strength": 1e400}')
    with pytest.raises(InputError, match=r"non-finite|not JSON"):
        read_dwell_plan(path)
    path.write_text('{"format": "ribbonplan/dwell-1", "air_kerma_strength": 1e12}')
    with pytest.raises(InputError, match="larger in magnitude"):
        read_dwell_plan(path)


def test_plan_round_trip_still_exact(files):
    plan = read_plan(files / "p.json")
    assert plan_to_dict(plan) == plan_data(files)


def test_scenario_errors_name_the_file(tmp_path):
    data = scenario_data()
    data["clearance"] = -1
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert caught.value.file == str(path) and caught.value.field == "clearance"


def test_tiny_direction_is_refused(tmp_path, capsys):
    data = scenario_data()
    data["ribbons"][0]["start"]["binormal"] = [1e-300, 0.0, 0.0]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    line = one_error(capsys, "inspect", path)
    assert "start.binormal" in line and "too short" in line


@pytest.mark.parametrize(
    "command, option",
    [("dicom", "--voxel"), ("export", "--transfer-tube"), ("dose", "--prescription")],
)
def test_huge_numbers_are_refused_as_the_readers_refuse_them(
    files, tmp_path, capsys, command, option
):
    out = tmp_path / "out"
    line = one_error(
        capsys, command, files / "s.yaml", files / "p.json", "--out", out, option, "1e308"
    )
    assert f"{option}: must be a finite number" in line and "at most 1e+06" in line, line
    assert not out.exists()
