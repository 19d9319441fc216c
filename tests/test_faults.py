"""Faults while writing (issue 18, "data safety"): ``kill -9`` during ``plan``, ``export`` or
``dose`` leaves the earlier result at the output path intact, and two processes writing the
same output leave one complete, valid result of one of them."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import trimesh
import yaml

from ribbonplan.io.files import PAUSE_BEFORE_COMMIT
from ribbonplan.io.plan import read_plan, write_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.testing import plan_of, steps_to_entry

RIBBONPLAN = [sys.executable, "-m", "ribbonplan.cli"]
#: Seconds a run may take to stage its outputs before a test gives up on it.
STAGING_TIMEOUT = 120.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """no-obstacle with a tumour (``s.yaml``) and a valid plan of it (``p.json``)."""
    folder = tmp_path_factory.mktemp("faults")
    data = yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())
    data["tumors"] = [{"sphere": {"center": [-8.0, 0.0, 55.0], "radius": 5.0}}]
    (folder / "s.yaml").write_text(yaml.safe_dump(data))
    problem = load_scenario(folder / "s.yaml")
    write_plan(
        plan_of(problem, [steps_to_entry(problem, s) for s in problem.ribbons]), folder / "p.json"
    )
    return folder


def start(*args: object, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [*RIBBONPLAN, *map(str, args)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
    )


def kill_when_staged(tmp_path: Path, *args: object) -> None:
    """Run a command that pauses once its outputs are staged (the test hook of
    :mod:`ribbonplan.io.files`) and ``kill -9`` it there; fail when it never gets there."""
    marker = tmp_path / "staged"
    process = start(*args, env=os.environ | {PAUSE_BEFORE_COMMIT: str(marker)})
    deadline = time.monotonic() + STAGING_TIMEOUT
    while not marker.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    errors = process.stderr.read().decode() if process.stderr else ""
    assert marker.exists(), f"the run never staged its outputs: {errors}"
    assert process.returncode == -signal.SIGKILL, "the run ended before the kill"
    marker.unlink()


def contents(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included), by relative path."""
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def visible(files: dict[str, bytes]) -> dict[str, bytes]:
    """``files`` without what lies in hidden folders (a killed run's staging)."""
    return {name: data for name, data in files.items() if not name.startswith(".")}


def run(*args: object) -> None:
    done = subprocess.run([*RIBBONPLAN, *map(str, args)], capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()


def test_plan_kill_and_concurrent_writers(files, tmp_path):
    out = tmp_path / "plan.json"
    shutil.copy(files / "p.json", out)
    earlier = out.read_bytes()
    kill_when_staged(tmp_path, "plan", files / "s.yaml", "--out", out, "--seed", 1, "-q")
    assert out.read_bytes() == earlier
    writers = [start("plan", files / "s.yaml", "--out", out, "--seed", s, "-q") for s in (2, 3)]
    assert [w.wait(timeout=300) for w in writers] == [0, 0]
    plan = read_plan(out)  # complete and valid: one writer's plan
    assert plan.status == "solved" and out.read_bytes() != earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_export_kill_and_concurrent_writers(files, tmp_path):
    references = {}
    for lumen in ("1.7", "1.75"):
        run(
            "export",
            files / "s.yaml",
            files / "p.json",
            "--out",
            tmp_path / lumen,
            "--lumen",
            lumen,
        )
        references[lumen] = _comparable(contents(tmp_path / lumen))
    out = tmp_path / "out"
    shutil.copytree(tmp_path / "1.75", out)
    earlier = contents(out)
    arguments = [files / "s.yaml", files / "p.json", "--out", out, "--lumen", "1.7"]
    kill_when_staged(tmp_path, "export", *arguments)
    assert visible(contents(out)) == earlier  # what it staged is hidden in out, moved in never
    writers = [
        start("export", files / "s.yaml", files / "p.json", "--out", out, "--lumen", lumen)
        for lumen in references
    ]
    assert [w.wait(timeout=300) for w in writers] == [0, 0]
    result = contents(out)
    assert not any(name.startswith(".") for name in result)  # stale staging removed
    assert _comparable(result) in references.values()  # all of one run, none of the other
    assert trimesh.load_mesh(out / "implant_with_channels.stl").is_watertight


def _comparable(files: dict[str, bytes]) -> dict[str, bytes]:
    """The outputs that depend only on the inputs (the viewer's page has random ids)."""
    return {name: data for name, data in files.items() if name.endswith((".stl", ".csv", ".svg"))}


def test_dose_kill_and_concurrent_writers(files, tmp_path):
    out = tmp_path / "dose"
    run("dose", files / "s.yaml", files / "p.json", "--out", out, "--prescription", 5)
    earlier = contents(out)
    kill_when_staged(tmp_path, "dose", files / "s.yaml", files / "p.json", "--out", out)
    assert visible(contents(out)) == earlier
    writers = [
        start("dose", files / "s.yaml", files / "p.json", "--out", out, "--prescription", gy)
        for gy in (6, 8)
    ]
    assert [w.wait(timeout=300) for w in writers] == [0, 0]
    dose = json.loads((out / "dose.json").read_text())
    dwells = json.loads((out / "dwells.json").read_text())
    assert dose["prescription"] == dwells["prescription"] in (6, 8)  # one run's pair
    assert not any(p.name.startswith(".") for p in out.iterdir())
