"""Work estimated before it is allocated (issue 28, "unbounded work inside the documented
limits"): the dose's point-dwell pairs, the organs' grids, the dwell-time LP, dwell files,
``plan --starts`` and ``--workers``. Each case is refused at once in one line naming the
field or option and the limit's option, exit 1, nothing written; the limits are lowered
through their options so that small inputs reach them."""

from __future__ import annotations

import json
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml

from ribbonplan import parallel
from ribbonplan.cli import main
from ribbonplan.dose import load_source
from ribbonplan.dose.kernel import BLOCK_PAIRS, DwellKernel
from ribbonplan.errors import InputError, WorkLimitError
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.starts import check_starts
from ribbonplan.testing import plan_of, steps_to_entry

from .commands import one_error

CORES = parallel.available_cores()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """no-obstacle with a tumour at its ribbon's dwell segment and a small organ
    (``s.yaml``), a plan of it (``p.json``) and its dose (``dose/dwells.json``)."""
    folder = tmp_path_factory.mktemp("work")
    data = yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())
    data["tumors"] = [{"sphere": {"center": [-8.0, 0.0, 74.0], "radius": 5.0}}]
    data["organs"] = [{"name": "big", "shape": {"sphere": {"center": [12, 0, 55], "radius": 15}}}]
    scenario = folder / "s.yaml"
    scenario.write_text(yaml.safe_dump(data))
    problem = load_scenario(scenario)
    write_plan(
        plan_of(problem, [steps_to_entry(problem, s) for s in problem.ribbons]), folder / "p.json"
    )
    assert main(["dose", str(scenario), str(folder / "p.json"), "--out", str(folder / "dose")]) == 0
    return folder


def earlier(folder: Path) -> dict[str, bytes]:
    """An earlier result in ``folder``: one file, returned as {name: bytes}."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "keep.txt").write_text("an earlier result")
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def contents(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


NUMBER = r"[0-9.e+]+"
COUNT = r"[0-9,]+"


def test_dose_pairs_are_counted_before_the_lp(files, tmp_path, capsys):
    out = tmp_path / "out"
    before = earlier(out)
    s, p = files / "s.yaml", files / "p.json"
    line = one_error(capsys, "dose", s, p, "--out", out, "--max-dose-pairs", "1000")
    assert re.fullmatch(
        rf"ribbonplan dose: error: {re.escape(str(s))}: organs\[0\] \(big\): needs about "
        rf"{NUMBER} point-dwell pairs \({COUNT} points of the tumours, organs, mucosa and normal "
        rf"tissue x 15 candidate dwells\), more than the limit 1e\+03; ask for less \(a coarser "
        r"coverage.grid, smaller organs or a larger step\) or raise the limit with "
        r"--max-dose-pairs N",
        line,
    ), line
    assert contents(out) == before


def test_the_organs_grid_boxes_are_counted_together(files, tmp_path, capsys):
    data = yaml.safe_load((files / "s.yaml").read_text())
    data["organs"] = [
        {"name": f"o{k}", "shape": {"sphere": {"center": [20, 0, 20 + k], "radius": 3}}}
        for k in range(50)
    ]
    scenario = tmp_path / "fifty.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    line = one_error(
        capsys, "dose", scenario, files / "p.json", "--out", out, "--max-grid-points", "2000"
    )
    # each organ's box alone (343 points) is within the limit, the first six together not
    assert line == (
        f"ribbonplan dose: error: {scenario}: organs[5] (o5): needs about 2.06e+03 grid points "
        "in the boxes of organs[0] to [5] at 1 mm, more than the limit 2e+03; ask for less "
        "(fewer or smaller organs or a coarser coverage.grid) or raise the limit with "
        "--max-grid-points N"
    )
    assert not out.exists()


def test_the_lp_is_counted_before_it_is_built(files, tmp_path, capsys):
    s, p, out = files / "s.yaml", files / "p.json", tmp_path / "out"
    line = one_error(capsys, "dose", s, p, "--out", out, "--max-lp-entries", "100")
    assert re.fullmatch(
        rf"ribbonplan dose: error: {re.escape(str(s))}: coverage.grid: needs about {NUMBER} "
        r"entries in the dwell-time LP \(its points x 15 candidate dwells\), more than the "
        r"limit 100; ask for less \(a coarser coverage.grid, smaller organs or a larger step\) "
        r"or raise the limit with --max-lp-entries N",
        line,
    ), line
    assert not out.exists()


def test_candidate_dwells_of_all_channels_are_counted(files, tmp_path, capsys):
    # 3 channels of 5 candidates each: every channel within 7, the three together not
    s, p, out = files / "s.yaml", files / "p.json", tmp_path / "out"
    line = one_error(capsys, "dose", s, p, "--out", out, "--max-dwells", "7")
    assert line == (
        f"ribbonplan dose: error: {s}: --step: needs about 10 candidate dwells in the plan's "
        "channels, more than the limit 7; ask for less (a larger step) or raise the limit "
        "with --max-dwells N"
    )
    assert not out.exists()


def big_dwell_file(files: Path, path: Path, count: int, last_time: float = 1.0) -> Path:
    """The fixture's dwell file with its dwells repeated (new indices) to ``count``."""
    document = json.loads((files / "dose" / "dwells.json").read_text())
    dwells = document["dwells"]
    document["dwells"] = [
        {**dwells[k % len(dwells)], "index": 100 + k, "time": 1.0} for k in range(count)
    ]
    document["dwells"][-1]["time"] = last_time
    path.write_text(json.dumps(document))
    return path


@pytest.mark.parametrize("command", ["dicom", "view"])
def test_a_dwell_file_is_counted_before_its_values_are_read(files, tmp_path, capsys, command):
    # the last dwell's time is out of range: the count comes first, so the file is refused at once
    dwells = big_dwell_file(files, tmp_path / "many.json", 50, last_time=1e300)
    out = tmp_path / "out"
    before = earlier(out)
    target = ["--out", out] if command == "dicom" else ["--html", out / "view.html"]
    argv = [command, files / "s.yaml", files / "p.json", "--dwells", dwells, *target]
    line = one_error(capsys, *argv, "--max-dwells", "20")
    assert line == (
        f"ribbonplan {command}: error: {dwells}: dwells: needs about 50 dwells in the file, "
        "more than the limit 20; ask for less (fewer dwells) or raise the limit with "
        "--max-dwells N"
    )
    assert contents(out) == before


@pytest.mark.parametrize("command", ["dicom", "view"])
def test_the_dose_grid_of_a_dwell_file_is_counted_first(files, tmp_path, capsys, command):
    dwells = files / "dose" / "dwells.json"
    out = tmp_path / "out"
    before = earlier(out)
    target = ["--out", out] if command == "dicom" else ["--html", out / "view.html"]
    argv = [command, files / "s.yaml", files / "p.json", "--dwells", dwells, *target]
    line = one_error(capsys, *argv, "--max-dose-pairs", "1000")
    spacing = "1" if command == "dicom" else "2"
    assert re.fullmatch(
        rf"ribbonplan {command}: error: --dwells: needs about {NUMBER} point-dwell pairs of the "
        rf"dose grid \({COUNT} points at {spacing} mm x [0-9]+ dwells with a time\), more than "
        r"the limit 1e\+03; ask for less \(fewer dwells\) or raise the limit with "
        r"--max-dose-pairs N",
        line,
    ), line
    assert contents(out) == before


def test_starts_are_counted_before_any_work(tmp_path, capsys):
    out = tmp_path / "p.json"
    out.write_text("an earlier plan")
    line = one_error(capsys, "plan", "no-obstacle", "--out", out, "--starts", "1000000000")
    assert line == (
        "ribbonplan plan: error: --starts: needs about 1e+09 starts, each an RRT + SQP "
        "pipeline, more than the limit 1e+03; ask for less (fewer starts) or raise the limit "
        "with --max-starts N"
    )
    line = one_error(
        capsys, "plan", "no-obstacle", "--out", out, "--starts", "3", "--max-starts", "2"
    )
    assert "needs about 3 starts" in line and line.endswith("--max-starts N")
    assert one_error(capsys, "plan", "no-obstacle", "--out", out, "--starts", "0") == (
        "ribbonplan plan: error: --starts: must be at least 1, got 0"
    )
    assert out.read_text() == "an earlier plan"
    with pytest.raises(InputError, match=r"^starts: needs about 1e\+09 starts"):
        check_starts(10**9)


def test_workers_are_at_most_the_cores(tmp_path, capsys):
    more = str(CORES + 1)
    expected = f"--workers: must be at most the {CORES} cores this process may run on, got {more}"
    out = tmp_path / "p.json"
    out.write_text("an earlier plan")
    line = one_error(
        capsys, "plan", "no-obstacle", "--out", out, "--starts", "2", "--workers", more
    )
    assert line == f"ribbonplan plan: error: {expected}"
    assert out.read_text() == "an earlier plan"
    design = tmp_path / "design"
    line = one_error(capsys, "design", "design-fig8", "--out", design, "--workers", more)
    assert line == f"ribbonplan design: error: {expected}"
    assert not design.exists()
    with pytest.raises(InputError, match=rf"^workers: must be at most the {CORES} cores"):
        parallel.map_ordered(abs, range(3), workers=CORES + 1)
    assert parallel.check_workers(None) == CORES


def test_the_lp_limit_in_the_library(files, limits):
    from ribbonplan.dose.optimize import Penalty, optimize_dwell_times

    source = load_source("vs2000")
    positions = np.array([[0.0, 0.0, z] for z in range(0, 20, 2)])
    kernel = DwellKernel(source, positions, np.tile([0.0, 0.0, 1.0], (10, 1)), 40700.0)
    points = np.array([[5.0, 0.0, z] for z in range(20)])
    coverage = Penalty("tumours", points, 7.0, np.full(20, 0.05), under=True)
    assert optimize_dwell_times(kernel, [coverage], 7.0).optimal
    limits(lp_entries=20 * 11 - 1)  # the 20 points' rows of 10 dwells, and one more each
    with pytest.raises(WorkLimitError, match=r"^coverage.grid: .* the work limit lp_entries$"):
        optimize_dwell_times(kernel, [coverage], 7.0)


def test_a_dose_at_many_points_takes_the_memory_of_a_block():
    source = load_source("vs2000")
    rng = np.random.default_rng(0)
    positions = rng.uniform(-10, 10, (50, 3))
    kernel = DwellKernel(source, positions, np.tile([0.0, 0.0, 1.0], (50, 1)), 40700.0)
    points = rng.uniform(-40, 40, (200_000, 3))  # 10^7 pairs: 80 MB as one matrix
    times = rng.uniform(0, 10, 50)
    tracemalloc.start()
    dose = kernel.dose(points, times)
    bound = kernel.dose_bound(points, 1.0, times)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20 * 2**20, peak  # a few blocks of BLOCK_PAIRS pairs and the results
    some = points[: 3 * BLOCK_PAIRS // 50]
    whole = kernel.rows(some) @ times
    np.testing.assert_allclose(dose[: len(some)], whole, rtol=1e-12)
    assert np.all(bound >= dose * (1 - 1e-12))
