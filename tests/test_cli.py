"""The command line as a user runs it: exit codes, one-line errors, no tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ribbonplan import __version__
from ribbonplan.cli import main
from ribbonplan.io.scenario import resolve_scenario_path

RIBBONPLAN = [sys.executable, "-m", "ribbonplan.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*RIBBONPLAN, *args], capture_output=True, text=True, timeout=120)


def test_inspect_builtin(capsys):
    assert main(["inspect", "implant-fig8"]) == 0
    out = capsys.readouterr().out
    for fragment in ("implant-fig8", "t2a", "disk", "tumours", "clearance", "total curvature"):
        assert fragment in out


def test_inspect_bad_scenario_is_one_line_without_traceback(tmp_path):
    data = yaml.safe_load(resolve_scenario_path("two-walls").read_text())
    data["ribbons"][0]["start"]["binormal"] = [0, 1, 0.5]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    result = run("inspect", str(path))
    assert result.returncode == 1
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "ribbons[0] (r1).start" in lines[0] and "not perpendicular" in lines[0]
    assert "Traceback" not in result.stderr


def test_inspect_missing_file():
    result = run("inspect", "does/not/exist.yaml")
    assert result.returncode == 1 and "does/not/exist.yaml" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_version_and_help():
    assert run("--version").stdout.strip() == f"ribbonplan {__version__}"
    help_text = run("--help").stdout
    assert "inspect" in help_text and "verify" in help_text and "implant-fig8" in help_text


def test_verbose_flag_on_commands(capsys):
    assert main(["inspect", "no-obstacle", "-v"]) == 0
    assert main(["-v", "inspect", "no-obstacle"]) == 0


def test_usage_error_exit_code():
    assert run("inspect").returncode == 2


@pytest.mark.parametrize(
    ("argv", "shown"),
    [
        (["dose", "--prescription", "1_0"], "argument --prescription: not a number: '1_0'"),
        (["export", "--lumen", "\u0661"], "argument --lumen: not a number: '\u0661'"),
        (["plan", "--seed", "1_0"], "argument --seed: not a whole number: '1_0'"),
        (["plan", "--max-grid-points", "\u0661\u0662"], "not a whole number: '\u0661\u0662'"),
    ],
)
def test_numbers_python_reads_but_a_user_does_not_write_are_usage_errors(argv, shown, capsys):
    with pytest.raises(SystemExit) as stopped:
        main([argv[0], "no-obstacle", "x.json", "--out", "o", *argv[1:]])
    assert stopped.value.code == 2
    assert shown in capsys.readouterr().err.strip().splitlines()[-1]


def test_console_script_installed():
    script = Path(sys.executable).parent / "ribbonplan"
    if not script.exists():
        pytest.fail(f"console script missing at {script}")
    result = subprocess.run([str(script), "--version"], capture_output=True, text=True)
    assert result.returncode == 0


def test_plan_writes_a_verified_plan_deterministically(tmp_path):
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    for out in (first, second):
        result = run("plan", "no-obstacle", "--out", str(out), "--seed", "3")
        assert result.returncode == 0, result.stderr
    assert first.read_bytes() == second.read_bytes()
    assert "plan written to" in result.stderr and "Traceback" not in result.stderr
    verified = run("verify", "no-obstacle", str(first))
    assert verified.returncode == 0, verified.stdout


def test_plan_qp_solvers_reach_the_same_objective(tmp_path):
    objectives = {}
    for solver in ("clarabel", "osqp"):
        out = tmp_path / f"{solver}.json"
        result = run("plan", "no-obstacle", "--out", str(out), "--qp-solver", solver, "-q")
        assert result.returncode == 0, result.stderr
        objectives[solver] = json.loads(out.read_text())["stages"]["sqp"]["objective"]
    assert objectives["clarabel"] == pytest.approx(objectives["osqp"], abs=1e-6)
    bad = run("plan", "no-obstacle", "--out", str(tmp_path / "x.json"), "--qp-solver", "cplex")
    assert bad.returncode == 2 and "--qp-solver" in bad.stderr


def test_plan_time_limit_on_the_cpu_clock(tmp_path):
    out = tmp_path / "p.json"
    result = run(
        "plan",
        "no-obstacle",
        "--out",
        str(out),
        "--stage",
        "rrt",
        "--clock",
        "cpu",
        "--time-limit",
        "1e-9",
    )
    assert result.returncode == 4, result.stderr
    assert "s of CPU time" in json.loads(out.read_text())["ribbons"][0]["reason"]
    bad = run("plan", "no-obstacle", "--out", str(out), "--clock", "sundial")
    assert bad.returncode == 2 and "--clock" in bad.stderr


def test_plan_quiet_prints_nothing(tmp_path):
    result = run("plan", "no-obstacle", "--out", str(tmp_path / "p.json"), "-q")
    assert result.returncode == 0 and result.stdout == "" and result.stderr == ""


def test_plan_with_unsolved_ribbon_exits_4_and_keeps_the_others(tmp_path):
    out = tmp_path / "p.json"
    args = ("--out", str(out), "--max-iterations", "2", "--stage", "rrt")
    result = run("plan", "implant-fig8", *args)
    assert result.returncode == 4, result.stderr
    plan = json.loads(out.read_text())
    assert plan["status"] == "partial"
    assert all(r["status"] == "solved" or r["reason"] for r in plan["ribbons"])
    assert run("verify", "implant-fig8", str(out)).returncode == 0


def test_failed_plan_run_leaves_earlier_output(tmp_path):
    out = tmp_path / "p.json"
    out.write_text("earlier")
    result = run("plan", "no-such-scenario", "--out", str(out))
    assert result.returncode == 1 and out.read_text() == "earlier"
    bad = run("plan", "no-obstacle", "--out", str(out), "--time-limit", "-1")
    assert bad.returncode == 1 and "time" in bad.stderr and out.read_text() == "earlier"


def test_plan_attempts_must_be_positive(tmp_path):
    result = run("plan", "no-obstacle", "--out", str(tmp_path / "p.json"), "--attempts", "0")
    assert result.returncode == 1 and "attempts" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_baseline_writes_a_scenario_and_plan_that_verify_and_coverage_read(tmp_path):
    result = run("baseline", "multi-ribbon", "--channels", "2", "--out", str(tmp_path), "-q")
    assert result.returncode == 0, result.stderr
    scenario = tmp_path / "multi-ribbon-single.yaml"
    plan = tmp_path / "multi-ribbon-single.json"
    names = [ribbon["name"] for ribbon in yaml.safe_load(scenario.read_text())["ribbons"]]
    assert names == ["r1.0", "r1.1", "r2.0", "r2.1", "r3.0", "r3.1"]
    assert run("verify", str(scenario), str(plan)).returncode == 0
    covered = run("coverage", str(scenario), str(plan), "--json")
    assert covered.returncode == 0 and json.loads(covered.stdout)["dwell_points"] == 12


def test_baseline_rejects_an_unknown_order(tmp_path):
    result = run("baseline", "multi-ribbon", "--out", str(tmp_path), "--order", "given")
    assert result.returncode == 2


def modules_loaded(*args: str) -> tuple[int, set[str]]:
    """The exit code of a command and the top-level modules it imported (in a fresh
    interpreter)."""
    code = (
        "import sys\nfrom ribbonplan.cli import main\n"
        f"try:\n    code = main({list(args)!r})\nexcept SystemExit as stop:\n    code = stop.code\n"
        "print('\\n', code, *sorted({name.split('.')[0] for name in sys.modules}))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    words = result.stdout.splitlines()[-1].split()  # the last line: after the command's output
    return int(words[0]), set(words[1:])


def test_help_imports_no_planner_or_plotting_library():
    code, loaded = modules_loaded("--help")
    assert code == 0 and "ribbonplan" in loaded
    assert not loaded & {"numpy", "plotly", "matplotlib", "trimesh", "scipy", "coal", "rich"}


def test_verify_and_dicom_import_no_plotting_library(tmp_path):
    from ribbonplan.io.plan import write_plan
    from ribbonplan.testing import plan_of, steps_to_entry

    problem = __import__("ribbonplan").load_scenario("no-obstacle")
    plan = write_plan(
        plan_of(problem, [steps_to_entry(problem, problem.ribbons[0])]), tmp_path / "p.json"
    )
    code, loaded = modules_loaded("verify", "no-obstacle", str(plan))
    assert code == 0 and not loaded & {"plotly", "matplotlib"}
    dicom = ["--out", str(tmp_path / "dicom"), "--voxel", "1"]
    code, loaded = modules_loaded("dicom", "no-obstacle", str(plan), *dicom)
    assert code == 0 and not loaded & {"plotly", "matplotlib"}  # the DICOM study draws nothing


#: Libraries of other commands (or of slow imports no command needs at its start).
OTHER_COMMANDS = {
    "plotly",
    "matplotlib",
    "pydicom",
    "highspy",
    "osqp",
    "jinja2",
    "skimage",
    "dask",
    "rt_utils",
}


@pytest.mark.parametrize("command", ["inspect", "plan"])
def test_inspect_and_plan_import_only_what_they_use(tmp_path, command):
    extra = ["--out", str(tmp_path / "plan.json"), "-q"] if command == "plan" else []
    code, loaded = modules_loaded(command, "no-obstacle", *extra)
    assert code == 0 and not loaded & OTHER_COMMANDS, loaded & OTHER_COMMANDS
    assert ("clarabel" in loaded) == (command == "plan")


def test_library_parameters_are_named_by_their_options():
    from ribbonplan.cli.common import flags_of, with_options

    text = "nothing exported (allow_thin_walls exports anyway); or raise the work limit dwells"
    assert with_options(text, flags_of("allow_thin_walls", "source")) == (
        "nothing exported (--allow-thin-walls exports anyway); or raise the limit with "
        "--max-dwells N"
    )
    assert with_options("the source model", flags_of("source")) == "the source model"
