"""Hostile values (issue 28, second campaign): DICOM person names and IDs, tg43 CSVs, organ
and other names, misleading messages and tracebacks. Every case ends in one line on stderr
and exit 1 with nothing written or overwritten, or in a correct result."""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import pydicom
import pydicom.filewriter
import pytest
import yaml

from ribbonplan.cli import main
from ribbonplan.errors import InputError, WorkLimitError
from ribbonplan.exporters.dicom.common import CHARACTER_SET, check_text
from ribbonplan.geometry.ribbon import sweep_counts
from ribbonplan.io.plan import read_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.limits import MIN_SIZE, check_work, set_work_limits, work_limits
from ribbonplan.tolerances import VERIFY_SAMPLE_SPACING
from ribbonplan.verifier import _longest_swept_step, _swept_steps

from .commands import one_error


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by its relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# ----------------------------------------------------------- DICOM person names and IDs


def test_dicom_names_in_any_script_read_back_exactly(files, tmp_path, capsys):
    out = tmp_path / "out"
    name, patient = "山田^太郎=やまだ^たろう", "Иванов-42"
    args = ["dicom", files / "s.yaml", files / "p.json", "--out", out, "--voxel", "4"]
    assert main([str(a) for a in [*args, "--patient-name", name, "--patient-id", patient]]) == 0
    capsys.readouterr()
    for path in out.rglob("*.dcm"):
        ds = pydicom.dcmread(path)
        assert ds.SpecificCharacterSet == CHARACTER_SET == "ISO_IR 192"
        assert (str(ds.PatientName), ds.PatientID) == (name, patient), path
    tool = shutil.which("dciodvfy")
    if tool is not None:
        result = subprocess.run([tool, str(out / "rtplan.dcm")], capture_output=True, text=True)
        lines = (result.stdout + result.stderr).splitlines()
        assert not [line for line in lines if line.startswith("Error")], lines
        assert not [line for line in lines if "haracter" in line], lines  # no charset complaint


@pytest.mark.parametrize(
    "option, value, problem",
    [
        ("--patient-name", "Doe\\John", "has a backslash, which DICOM reads as a second value"),
        ("--patient-name", "Doe\x1b[31m^John", "control or unprintable character '\\x1b'"),
        ("--patient-name", "Doe\r^John", "control or unprintable character '\\r'"),
        ("--patient-id", "id\x00", "control or unprintable character '\\x00'"),
        ("--patient-name", "x" * 10**5, "a component group of 100000 characters, more than"),
        ("--patient-name", "a=b=c=d", "has 4 component groups (=), more than DICOM PN's 3"),
        ("--patient-name", "a^b^c^d^e^f", "has 6 components (^) in a group, more than"),
        ("--patient-name", " Doe", "begins or ends with a space, which DICOM drops"),
        ("--patient-id", "7" * 65, "has 65 characters, more than DICOM LO's 64"),
        ("--machine", "m" * 17, "has 17 characters, more than DICOM SH's 16"),
        ("--machine", "", "must be 1 to 16 characters, got none"),
    ],
)
def test_dicom_names_dicom_cannot_hold_are_refused(files, tmp_path, capsys, option, value, problem):
    out = tmp_path / "out"
    args = ["dicom", files / "s.yaml", files / "p.json", "--out", out, "--voxel", "4"]
    assert main([str(a) for a in args]) == 0
    capsys.readouterr()
    before = snapshot(out)
    line = one_error(capsys, *args, option, value)
    assert line.startswith(f"ribbonplan dicom: error: {option}: "), line
    assert problem in line and len(line) < 200, line
    assert snapshot(out) == before  # the earlier study is untouched


def test_check_text_accepts_what_reads_back():
    for value, vr in (("ribbonplan^phantom", "PN"), ("", "PN"), ("Müller-Lüdenscheidt", "LO")):
        assert check_text(value, vr, "field") == value
    with pytest.raises(InputError, match=r"^organ: has a backslash"):
        check_text("a\\b", "LO", "organ")


def test_a_scenario_name_with_a_backslash_is_refused_by_dicom(files, tmp_path, capsys):
    scenario, plan = tmp_path / "s.yaml", tmp_path / "p.json"
    text = (files / "s.yaml").read_text().replace("name: no-obstacle", "name: 'no\\obstacle'")
    scenario.write_text(text)
    document = json.loads((files / "p.json").read_text())
    plan.write_text(json.dumps(document | {"scenario": "no\\obstacle"}))
    out = tmp_path / "out"
    line = one_error(capsys, "dicom", scenario, plan, "--out", out, "--voxel", "4")
    assert line.startswith(f"ribbonplan dicom: error: {scenario}: name: has a backslash"), line
    assert not out.exists()


# ----------------------------------------------------------- names in the scenario


def scenario_with(tmp_path: Path, **changes) -> Path:
    """no-obstacle's scenario with the top-level ``changes``, as ``tmp_path / "s.yaml"``."""
    data = yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data | changes))
    return path


def organ(name: str, z: float) -> dict:
    return {"name": name, "shape": {"sphere": {"center": [0.0, 40.0, z], "radius": 3.0}}}


def test_two_organs_of_one_name_are_refused(tmp_path, capsys):
    path = scenario_with(tmp_path, organs=[organ("rectum", 20.0), organ("rectum", 60.0)])
    line = one_error(capsys, "inspect", path)
    assert line == (
        f"ribbonplan inspect: error: {path}: organs: organs[1].name 'rectum' is the name of "
        "organs[0] too (each organ's dose is reported under its name)"
    )


@pytest.mark.parametrize("where", ["organ", "ribbon", "scenario"])
def test_names_with_control_characters_are_refused_and_shown_escaped(tmp_path, capsys, where):
    bad = "rec\x1b[31mtum\r\x00"
    data = yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())
    changes = {"name": bad}
    if where == "organ":
        changes = {"organs": [organ(bad, 20.0)]}
    elif where == "ribbon":
        changes = {"ribbons": [data["ribbons"][0] | {"name": bad}]}
    path = scenario_with(tmp_path, **changes)
    code = main(["inspect", str(path)])
    captured = capsys.readouterr()
    assert code == 1 and captured.out == ""
    assert "\x1b" not in captured.err and "\r" not in captured.err and "\x00" not in captured.err
    assert len(captured.err.splitlines()) == 1, captured.err
    assert "name: has the control or unprintable character '\\x1b'" in captured.err
    if where != "scenario":
        assert "(rec\\x1b[31mtum\\r\\x00).name" in captured.err  # the field, escaped


# ----------------------------------------------------------- misleading messages


def test_a_bad_catheter_is_blamed_on_the_catheter(files, tmp_path, capsys):
    out = tmp_path / "out"
    line = one_error(
        capsys, "export", files / "s.yaml", files / "p.json", "--out", out, "--catheter", "3"
    )
    assert line == (
        "ribbonplan export: error: --catheter: lumen 1.75 mm is narrower than the catheter 3.0 mm"
    )
    assert not out.exists()


@pytest.mark.parametrize("command", ["export", "dicom"])
def test_a_bad_scenario_lumen_is_blamed_on_the_scenario(files, tmp_path, capsys, command):
    path = scenario_with(tmp_path, printing={"catheter": 40.0, "lumen": 50.0})
    out = tmp_path / "out"
    line = one_error(capsys, command, path, files / "p.json", "--out", out)
    assert line == (
        f"ribbonplan {command}: error: {path}: printing.lumen: 50 mm is too wide for channels "
        "bending at radius 10 mm (the tube would fold into itself)"
    )
    assert not out.exists()
    line = one_error(capsys, command, path, files / "p.json", "--out", out, "--lumen", "60")
    assert line.startswith(f"ribbonplan {command}: error: --lumen: 60 mm is too wide"), line


def test_work_past_a_limit_by_one_shows_two_different_numbers(files, capsys):
    problem = load_scenario(files / "s.yaml")
    plan = read_plan(files / "p.json")
    longest = _longest_swept_step(problem.limits)
    total = sum(
        2 + int(sweep_counts(_swept_steps(r, longest), VERIFY_SAMPLE_SPACING).sum())
        for r in plan.ribbons
    )
    limit = str(total - 1)
    line = one_error(
        capsys, "verify", files / "s.yaml", files / "p.json", "--max-sweep-samples", limit
    )
    assert f"needs about {total} cross-sections" in line, line
    assert f"more than the limit {total - 1}; ask for less" in line, line
    assert (
        main(
            [
                "verify",
                str(files / "s.yaml"),
                str(files / "p.json"),
                "--max-sweep-samples",
                str(total),
            ]
        )
        == 0
    )


def test_check_work_rounds_to_three_digits_when_they_differ():
    before = set_work_limits(sweep_samples=10**5)
    try:
        for count, shown in ((100001, "100001"), (8.24e9, "8.24e+09"), (math.inf, "inf")):
            with pytest.raises(WorkLimitError) as error:
                check_work("sweep_samples", count, "ribbons", "cross-sections", "fewer")
            limit = "100000" if count == 100001 else "1e+05"
            assert f"needs about {shown} cross-sections, more than the limit {limit};" in str(
                error.value
            )
    finally:
        set_work_limits(**vars(before))


# ----------------------------------------------------------- tracebacks


def test_a_lumen_wider_than_the_pitch_is_refused_before_any_work(files, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["export", files / "s.yaml", files / "p.json", "--out", out, "--allow-thin-walls"]
    line = one_error(capsys, *args, "--lumen", "2.49")
    assert line == (
        "ribbonplan export: error: --lumen: 2.49 mm is too wide for the pitch 2.5 mm: "
        "neighbouring channels' lumens (24-sided, 2.511 mm corner to corner) would touch or "
        "merge; the lumen must be under 2.4786 mm"
    )
    assert not out.exists()


def test_dicom_on_a_full_disk_is_one_clean_line(files, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    args = ["dicom", files / "s.yaml", files / "p.json", "--out", out, "--voxel", "4"]
    assert main([str(a) for a in args]) == 0
    capsys.readouterr()
    before = snapshot(out)
    real = pydicom.filewriter.write_data_element

    def full(fp, element, *rest, **options):
        if element.tag == 0x7FE00010:  # Pixel Data: the disk fills up
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fp, element, *rest, **options)

    monkeypatch.setattr(pydicom.filewriter, "write_data_element", full)
    line = one_error(capsys, *args)
    assert line == f"ribbonplan dicom: error: {out}: cannot write: No space left on device ({out})"
    assert snapshot(out) == before
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no staging left


@pytest.mark.parametrize(
    "obstacle, field",
    [
        ({"box": {"center": [0.0, 0.0, 50.0], "size": [10.0, 10.0, 1e-300]}}, "box.size[2]"),
        ({"sphere": {"center": [0.0, 0.0, 50.0], "radius": 1e-300}}, "sphere.radius"),
        (
            {"cylinder": {"center": [0, 0, 50], "axis": [0, 0, 1], "radius": 3.0, "height": 0.001}},
            "cylinder.height",
        ),
    ],
)
def test_degenerate_solids_are_refused_without_warnings(tmp_path, capsys, obstacle, field):
    path = scenario_with(tmp_path, obstacles=[obstacle])
    value = obstacle[field.split(".")[0]][field.split(".")[1].split("[")[0]]
    value = value[2] if isinstance(value, list) else value
    line = one_error(capsys, "inspect", path)
    assert line == (
        f"ribbonplan inspect: error: {path}: obstacles[0].{field}: must be greater than or "
        f"equal to {MIN_SIZE}, got {value!r}"
    )


# ----------------------------------------------------------- tg43 CSVs


def tg43(tmp_path: Path, text: str, *options: str) -> tuple[list[str], Path]:
    given, out = tmp_path / "points.csv", tmp_path / "out.csv"
    given.write_text(text)
    args = ["tg43", "--source", "vs2000", "--along-away", given, "--out", out, *options]
    return [str(a) for a in args], out


@pytest.mark.parametrize(
    "text, problem",
    [
        ("z_cm,y_cm\n1_0,1\n", "line 2: z_cm: not a number: '1_0' (digits, a sign, a point"),
        ("z_cm,y_cm\n1,1\n\n1,2,3\n", "line 4: has 3 fields, the header 2"),
        ("z_cm,y_cm,y_cm\n1,1,5\n", "the header names y_cm twice"),
        ("z_cm,y_cm\n1e7,1\n", "line 2: z_cm: must be a finite number in cm of magnitude at most"),
        ("z_cm,y_cm\n1,\u0661\n", "line 2: y_cm: not a number: '\u0661'"),  # an Arabic-Indic 1
    ],
)
def test_tg43_csv_values_are_read_exactly_or_refused(tmp_path, capsys, text, problem):
    args, out = tg43(tmp_path, text)
    out.write_text("earlier\n")
    line = one_error(capsys, *args)
    assert line.startswith(f"ribbonplan tg43: error: {tmp_path / 'points.csv'}: {problem}"), line
    assert out.read_text() == "earlier\n"


def test_tg43_rows_are_counted_before_they_are_parsed(tmp_path, capsys):
    args, out = tg43(tmp_path, "z_cm,y_cm\r\n" + "1,1\r\n" * 1001)
    line = one_error(capsys, *args, "--max-tg43-points", "1000")
    assert line == (
        f"ribbonplan tg43: error: {tmp_path / 'points.csv'}: needs about 1001 points (one a "
        "line), more than the limit 1000; ask for less (fewer lines) or raise the limit with "
        "--max-tg43-points N"
    )
    assert not out.exists()
    assert main([*args, "--max-tg43-points", "1001"]) == 0
    assert len(out.read_text().splitlines()) == 1002
    assert work_limits().tg43_points == 10**6  # the default, documented
