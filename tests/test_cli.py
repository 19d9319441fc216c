"""The command line as a user runs it: exit codes, one-line errors, no tracebacks."""

from __future__ import annotations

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


def test_console_script_installed():
    script = Path(sys.executable).parent / "ribbonplan"
    if not script.exists():
        pytest.fail(f"console script missing at {script}")
    result = subprocess.run([str(script), "--version"], capture_output=True, text=True)
    assert result.returncode == 0
