"""No command writes over or removes one of its own inputs (issue 28, "Data lost"): an input
(the scenario, a mesh it names, the plan, ``--dwells``, ``--along-away``) that an output would
replace, or that lies inside a folder an output replaces as a whole (``dicom``'s ``ct/``,
``export``'s ``slicer/``, ``design``'s ``dose/``), is refused before any work with exit 1 and
one line naming the option and the input, and nothing is written; a failing ``baseline``
leaves the earlier result untouched."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import trimesh
import yaml

from ribbonplan.cli import main
from ribbonplan.cli.common import INPUT_ARGUMENTS, command_inputs
from ribbonplan.io.files import check_output_path
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.testing import implant_fig8_plan

REPLACES = "a folder this command replaces as a whole, holds an input of this command"
WRITES_OVER = "is an input of this command"
#: The arguments that name what a command writes.
OUTPUTS = ("out", "html", "png")


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> Path:
    """implant-fig8 (``s.yaml``), its hand-built valid plan (``p.json``), a small sphere mesh
    away from every dwell segment (``ob.stl``), design-fig8 (``design.yaml``) and a tg43 CSV
    (``points.csv``)."""
    folder = tmp_path_factory.mktemp("inputs")
    (folder / "s.yaml").write_text(resolve_scenario_path("implant-fig8").read_text())
    write_plan(implant_fig8_plan(load_scenario(folder / "s.yaml")), folder / "p.json")
    sphere = trimesh.creation.icosphere(radius=3.0)
    sphere.apply_translation([0.0, 0.0, 60.0])
    sphere.export(folder / "ob.stl")
    (folder / "design.yaml").write_text(resolve_scenario_path("design-fig8").read_text())
    (folder / "points.csv").write_text("z_cm,y_cm\n0,1\n")
    return folder


def place(source: Path, target: Path) -> Path:
    """A copy of ``source`` at ``target`` (folders made); ``target``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)
    return target


def with_mesh(src: Path, scenario: Path, mesh: Path) -> Path:
    """implant-fig8 with ``mesh`` (a copy of ``ob.stl``) as its obstacle, written to
    ``scenario``; ``scenario``."""
    place(src / "ob.stl", mesh)
    data = yaml.safe_load((src / "s.yaml").read_text())
    data["obstacles"] = [{"mesh": {"path": str(mesh.relative_to(scenario.parent))}}]
    scenario.parent.mkdir(parents=True, exist_ok=True)
    scenario.write_text(yaml.safe_dump(data))
    return scenario


# Each case: (src, tmp) -> (argv, the input at risk, the option named, the words expected).
Case = Callable[[Path, Path], tuple[list, Path, str, str]]


def dicom_dwells_is_rtdose(src, tmp):
    dwells = place(src / "p.json", tmp / "out" / "rtdose.dcm")
    argv = ["dicom", src / "s.yaml", src / "p.json", "--dwells", dwells, "--out", tmp / "out"]
    return argv, dwells, "--out", WRITES_OVER


def dicom_dwells_in_ct(src, tmp):
    dwells = place(src / "p.json", tmp / "out" / "ct" / "dwells.json")
    argv = ["dicom", src / "s.yaml", src / "p.json", "--dwells", dwells, "--out", tmp / "out"]
    return argv, dwells, "--out", REPLACES


def dicom_plan_in_ct(src, tmp):
    plan = place(src / "p.json", tmp / "out" / "ct" / "p.json")
    return ["dicom", src / "s.yaml", plan, "--out", tmp / "out"], plan, "--out", REPLACES


def export_plan_in_slicer(src, tmp):
    plan = place(src / "p.json", tmp / "out" / "slicer" / "p.json")
    return ["export", src / "s.yaml", plan, "--out", tmp / "out"], plan, "--out", REPLACES


def export_scenario_in_slicer(src, tmp):
    scenario = place(src / "s.yaml", tmp / "out" / "slicer" / "deep" / "s.yaml")
    argv = ["export", scenario, src / "p.json", "--out", tmp / "out"]
    return argv, scenario, "--out", REPLACES


def export_mesh_in_slicer(src, tmp):
    mesh = tmp / "out" / "slicer" / "ob.stl"
    scenario = with_mesh(src, tmp / "out" / "s.yaml", mesh)
    argv = ["export", scenario, src / "p.json", "--out", tmp / "out"]
    return argv, mesh, "--out", REPLACES


def export_plan_through_a_symlink_into_slicer(src, tmp):
    place(src / "p.json", tmp / "out" / "slicer" / "p.json")
    (tmp / "alias").symlink_to(tmp / "out" / "slicer")
    given = tmp / "alias" / "p.json"
    return ["export", src / "s.yaml", given, "--out", tmp / "out"], given, "--out", REPLACES


def export_into_a_symlinked_slicer(src, tmp):
    plan = place(src / "p.json", tmp / "mine" / "p.json")
    (tmp / "out").mkdir()
    (tmp / "out" / "slicer").symlink_to(tmp / "mine")
    return ["export", src / "s.yaml", plan, "--out", tmp / "out"], plan, "--out", REPLACES


def design_scenario_in_dose(src, tmp):
    scenario = place(src / "design.yaml", tmp / "out" / "dose" / "design.yaml")
    return ["design", scenario, "--out", tmp / "out", "-q"], scenario, "--out", REPLACES


def dose_plan_is_dwells_json(src, tmp):
    plan = place(src / "p.json", tmp / "out" / "dwells.json")
    return ["dose", src / "s.yaml", plan, "--out", tmp / "out"], plan, "--out", WRITES_OVER


def view_html_is_the_dwell_file(src, tmp):
    dwells = place(src / "p.json", tmp / "dwells.json")
    argv = ["view", src / "s.yaml", src / "p.json", "--dwells", dwells, "--html", dwells]
    return argv, dwells, "--html", WRITES_OVER


def baseline_scenario_is_its_output(src, tmp):
    scenario = place(src / "s.yaml", tmp / "out" / "implant-fig8-garg.yaml")
    argv = ["baseline", scenario, "--method", "garg", "--out", tmp / "out", "-q"]
    return argv, scenario, "--out", WRITES_OVER


def plan_out_is_a_mesh(src, tmp):
    mesh = tmp / "ob.stl"
    scenario = with_mesh(src, tmp / "s.yaml", mesh)
    return ["plan", scenario, "--out", mesh, "-q"], mesh, "--out", WRITES_OVER


def tg43_out_is_along_away(src, tmp):
    points = place(src / "points.csv", tmp / "points.csv")
    argv = ["tg43", "--source", "vs2000", "--along-away", points, "--out", points]
    return argv, points, "--out", WRITES_OVER


CASES: list[Case] = [
    dicom_dwells_is_rtdose,
    dicom_dwells_in_ct,
    dicom_plan_in_ct,
    export_plan_in_slicer,
    export_scenario_in_slicer,
    export_mesh_in_slicer,
    export_plan_through_a_symlink_into_slicer,
    export_into_a_symlinked_slicer,
    design_scenario_in_dose,
    dose_plan_is_dwells_json,
    view_html_is_the_dwell_file,
    baseline_scenario_is_its_output,
    plan_out_is_a_mesh,
    tg43_out_is_along_away,
]


def snapshot(folder: Path) -> dict[str, bytes | str]:
    """Every entry under ``folder``: a file's bytes, a folder as ``/``, a symlink's target."""
    entries: dict[str, bytes | str] = {}
    for path in sorted(folder.rglob("*")):
        name = str(path.relative_to(folder))
        if path.is_symlink():
            entries[name] = f"-> {path.readlink()}"
        elif path.is_dir():
            entries[name] = "/"
        else:
            entries[name] = path.read_bytes()
    return entries


@pytest.mark.parametrize("case", CASES, ids=lambda case: case.__name__)
def test_an_input_is_never_written_over_or_removed(case, sources, tmp_path, capsys):
    argv, at_risk, option, words = case(sources, tmp_path)
    before = snapshot(tmp_path)
    code = main([str(arg) for arg in argv])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 1, err
    assert len(lines) == 1 and "Traceback" not in err, err
    command = argv[0]
    assert lines[0].startswith(f"ribbonplan {command}: error: {option}: "), lines[0]
    assert words in lines[0] and f"({at_risk})" in lines[0], lines[0]
    assert snapshot(tmp_path) == before  # nothing written, moved or removed


def test_an_input_beside_a_replaced_folder_is_kept_and_not_refused(tmp_path):
    out = tmp_path / "out"
    (out / "ct").mkdir(parents=True)
    beside = out / "ct.json"
    beside.write_text("{}")
    writes = ("ct/", "rtplan.dcm")
    assert check_output_path(out, "out", folder=True, inputs=[beside], writes=writes) == out
    elsewhere = tmp_path / "ctx" / "dwells.json"  # a name that begins like ct, not inside it
    assert check_output_path(out, "out", folder=True, inputs=[elsewhere], writes=writes) == out


def test_every_file_argument_is_an_input():
    """Each command's arguments that name a file or folder it reads are in INPUT_ARGUMENTS,
    so that :func:`command_inputs` counts them; and each is counted when given."""
    from ribbonplan.cli import COMMANDS, build_parser

    readers = set()
    for command in COMMANDS:
        parser = build_parser(command)
        sub = next(a for a in parser._actions if a.dest == "command").choices[command]
        for action in sub._actions:
            metavar = str(action.metavar or "")
            named = metavar.endswith((".json", ".csv")) or metavar in ("PLAN", "DICOM_DIR")
            if named and action.dest not in OUTPUTS:
                readers.add(action.dest)
    assert readers == set(INPUT_ARGUMENTS)

    class Args:
        pass

    args = Args()
    for name in INPUT_ARGUMENTS:
        setattr(args, name, f"{name}.x")
    assert command_inputs(args) == [Path(f"{name}.x") for name in INPUT_ARGUMENTS]


def test_a_failing_garg_baseline_leaves_the_earlier_one_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    good = ["baseline", "implant-fig8", "--method", "garg", "--channels", "1"]
    assert main([*good, "--time-limit", "0.5", "--out", str(out), "-q"]) in (0, 4)
    names = ["implant-fig8-garg.json", "implant-fig8-garg.yaml"]
    assert sorted(p.name for p in out.iterdir()) == names
    before = snapshot(out)
    capsys.readouterr()
    bad = ["baseline", "implant-fig8", "--method", "garg", "--channels", "6", "--out", str(out)]
    assert main([*bad, "-q"]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "ribbonplan baseline: error: --method garg: the single channels do not fit: ribbons["
    ), lines
    assert "overlaps" in lines[0] and str(out) not in lines[0]  # the file was never written
    assert snapshot(out) == before
    scenario, plan = (out / name for name in reversed(names))
    assert main(["verify", str(scenario), str(plan)]) == 0
    assert main([*bad[:-1], str(tmp_path / "fresh"), "-q"]) == 1
    assert not (tmp_path / "fresh").exists()
