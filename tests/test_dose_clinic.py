"""``ribbonplan dose`` as a physicist judges it, on the plans ``ribbonplan plan`` makes: the
demo plan and implant-oar, each checked by an independent dose calculation of the dwell file
(tests/independent_dose.py), hard organ limits, refusals, decay, robustness, bad input."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ribbonplan.cli import main
from ribbonplan.dose.decay import calibration
from ribbonplan.dose.statistics import d2cc
from ribbonplan.errors import LimitsMissedError
from ribbonplan.evaluation.dose import DoseOptions, plan_dose
from ribbonplan.evaluation.structures import mucosa_points, organ_points
from ribbonplan.geometry.inside import grid_points_inside, inside_mask
from ribbonplan.io.plan import read_plan, write_plan
from ribbonplan.io.scenario import load_scenario
from ribbonplan.pipeline import export_dose
from ribbonplan.pipeline import plan as plan_of

from .independent_dose import dose_from_file


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """implant-fig8 and implant-oar with the plans ``ribbonplan plan`` makes (seed 0), and a
    folder holding them."""
    folder = tmp_path_factory.mktemp("clinic")
    found = {}
    for name in ("implant-fig8", "implant-oar"):
        problem = load_scenario(name)
        found[name] = (problem, write_plan(plan_of(problem, seed=0), folder / f"{name}.json"))
    return folder, found


def dose(scenario: str | Path, plan: Path, out: Path, *options: str) -> tuple[int, dict]:
    """Run ``ribbonplan dose ... --json``; (exit code, the printed document or {})."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["dose", str(scenario), str(plan), "--out", str(out), "--json", *options])
    text = printed.getvalue()
    return code, json.loads(text) if code == 0 else {}


def normal_tissue_cc(problem, dwells: Path, level: float) -> float:
    """Normal tissue (outside the implant and the tumours) at >= ``level`` Gy (cm^3), by the
    independent calculation on a 2 mm grid over the implant's box and 40 mm around it."""
    spacing = 2.0
    low = np.floor((problem.implant.mesh.bounds[0] - 40) / spacing).astype(int)
    high = np.ceil((problem.implant.mesh.bounds[1] + 40) / spacing).astype(int)
    shape = tuple(high - low + 1)
    tissue = ~inside_mask(problem.implant.mesh, spacing, low, shape)
    for tumour in problem.tumors:
        tissue &= ~inside_mask(tumour.mesh, spacing, low, shape)
    points = (np.argwhere(tissue) + low) * spacing
    return float(np.count_nonzero(dose_from_file(dwells, points) >= level)) * spacing**3 / 1000


def test_the_demo_plan_is_one_a_physicist_would_sign(planned):
    """Done-when of issue 23 on the demo plan, every figure from the dwell file alone."""
    folder, found = planned
    problem, plan = found["implant-fig8"]
    code, document = dose("implant-fig8", plan, folder / "demo")
    assert code == 0
    dwells = folder / "demo" / "dwells.json"
    points = np.vstack([grid_points_inside(t.mesh, 1.0) for t in problem.tumors])
    tumour = dose_from_file(dwells, points)
    v100 = float(np.mean(tumour >= 7.0 * (1 - 1e-9)))
    assert v100 >= 0.95
    assert v100 == pytest.approx(document["statistics"]["all"]["V100"], abs=1.5 / len(points))
    normal = normal_tissue_cc(problem, dwells, 7.0)
    assert normal <= 70.0
    assert normal == pytest.approx(document["normal_tissue"]["V100_cc"], rel=0.01)
    surface, _, _ = mucosa_points(problem)
    mucosa = dose_from_file(dwells, surface)
    assert np.mean(mucosa >= 14.0) <= 0.18
    times = np.array([d["time"] for d in json.loads(dwells.read_text())["dwells"]])
    assert times.max() <= 0.2 * times.sum()
    assert document["loading"]["longest_dwell_share"] == pytest.approx(times.max() / times.sum())
    assert document["indices"]["COIN"] > 0.05 and 0 < document["indices"]["DHI"] < 1


def test_implant_oar_keeps_every_organ_within_its_limit(planned):
    folder, found = planned
    problem, plan = found["implant-oar"]
    code, document = dose("implant-oar", plan, folder / "oar")
    assert code == 0 and document["statistics"]["all"]["V100"] >= 0.95
    dwells = folder / "oar" / "dwells.json"
    for organ, report in zip(organ_points(problem), document["organs"], strict=True):
        assert report["name"] == organ.organ.name and report["within_limit"] is True
        value = d2cc(dose_from_file(dwells, organ.points), organ.spacing)
        assert value <= organ.organ.d2cc
        assert value == pytest.approx(report["D2cc"], rel=1e-9)
        assert report["Dmax"] >= report["D0.1cc"] >= report["D1cc"] >= report["D2cc"]
    assert document["optimizer"]["hard_organ_limits"] is True


def test_a_limit_that_costs_coverage_is_refused_or_written_on_request(planned, tmp_path, capsys):
    _, found = planned
    _, plan = found["implant-oar"]
    text = Path(load_scenario("implant-oar").source).read_text()
    tight = tmp_path / "implant-oar.yaml"
    tight.write_text(text.replace("d2cc: 5.0", "d2cc: 3.5"))
    capsys.readouterr()
    code, _ = dose(tight, plan, tmp_path / "out")
    error = capsys.readouterr().err.strip()
    assert code == 6 and not (tmp_path / "out").exists()
    assert "\n" not in error and "rectum D2cc <= 3.5 Gy" in error and "V100 at" in error
    assert "below --min-v100 95%" in error and "--allow-missed-limits writes" in error
    with pytest.raises(LimitsMissedError, match=r"below min_v100 95%.*allow_missed_limits"):
        export_dose(load_scenario(tight), read_plan(plan), tmp_path / "out")  # its own words
    assert not (tmp_path / "out").exists()
    code, document = dose(tight, plan, tmp_path / "out", "--allow-missed-limits")
    assert code == 0 and document["statistics"]["all"]["V100"] < 0.95
    assert "ribbonplan: warning: the organ limits leave V100" in capsys.readouterr().err
    assert document["optimizer"]["binding_limits"] == ["rectum"]
    assert all(organ["within_limit"] for organ in document["organs"])
    code, soft = dose(tight, plan, tmp_path / "soft", "--soft-organs")
    assert code == 0 and soft["optimizer"]["hard_organ_limits"] is False


def test_a_limit_on_an_organ_under_2_cc_is_refused(planned, tmp_path, capsys):
    _, found = planned
    _, plan = found["implant-oar"]
    text = Path(load_scenario("implant-oar").source).read_text()
    small = tmp_path / "implant-oar.yaml"  # a bladder of 1.4 cm^3: no D2cc to limit
    small.write_text(text.replace("radius: 14", "radius: 7"))
    capsys.readouterr()
    code, _ = dose(small, plan, tmp_path / "out")
    error = capsys.readouterr().err.strip()
    assert code == 1 and not (tmp_path / "out").exists()
    assert "\n" not in error and "organs[1].d2cc: bladder holds 1." in error, error
    code, soft = dose(small, plan, tmp_path / "soft", "--soft-organs")
    assert code == 0 and soft["organs"][1]["D2cc"] is None


def test_organ_d2cc_converges_on_cell_centres():
    """D2cc on the 1 mm cell centres within 1 % of a 0.25 mm grid, for an organ whose faces
    lie on grid planes (where grid nodes would drop a whole layer)."""
    from ribbonplan.dose import load_source
    from ribbonplan.dose.kernel import DwellKernel
    from ribbonplan.geometry.shapes import cylinder_mesh

    organ = cylinder_mesh([0.0, -38.0, 35.0], [0.0, 0.0, 1.0], 9.0, 60.0)  # ends at z 5, 65
    kernel = DwellKernel(
        load_source("vs2000"),
        np.array([[0.0, -24.0, 30.0], [0.0, -24.0, 40.0]]),
        np.array([[0.0, 0.0, 1.0]] * 2),
        40700.0,
    )
    times = np.array([100.0, 50.0])
    coarse = d2cc(kernel.dose(grid_points_inside(organ, 1.0, offset=0.5), times), 1.0)
    fine = d2cc(kernel.dose(grid_points_inside(organ, 0.25, offset=0.5), times), 0.25)
    assert coarse == pytest.approx(fine, rel=0.01)


def test_decay_from_the_calibration_date(planned, tmp_path):
    _, found = planned
    problem, plan = found["implant-fig8"]
    calibrated = calibration(45000.0, "2026-11-20", "2026-12-05", 73.83)
    options = ["--air-kerma", "45000", "--calibration-date", "2026-11-20"]
    code, document = dose(
        "implant-fig8", plan, tmp_path / "a", *options, "--treatment-date", "2026-12-05"
    )
    assert code == 0
    strength = calibrated.treatment_air_kerma
    assert document["air_kerma_strength"] == pytest.approx(strength, rel=1e-12)
    written = json.loads((tmp_path / "a" / "dwells.json").read_text())
    assert written["calibration"]["date"] == "2026-11-20"
    assert written["calibration"]["air_kerma_strength"] == 45000.0
    assert document["calibration"] == written["calibration"]  # one block, both files
    printed = io.StringIO()  # the tables, not --json: they once failed on the calibration
    with contextlib.redirect_stdout(printed):
        tables = ["dose", "implant-fig8", str(plan), "--out", str(tmp_path / "b"), *options]
        assert main([*tables, "--treatment-date", "2026-12-05"]) == 0
    assert f"S_K {strength:.6g} U on 2026-12-05 (45000 U on 2026-11-20)" in printed.getvalue()
    direct = plan_dose(problem, read_plan(plan), DoseOptions(air_kerma=strength))
    assert document["total_time"] == pytest.approx(direct.dwells.total_time, rel=1e-6)


def test_robustness(planned, tmp_path):
    _, found = planned
    _, plan = found["implant-oar"]
    code, document = dose("implant-oar", plan, tmp_path / "r", "--robustness")
    assert code == 0
    rows = {row["case"]: row for row in document["robustness"]}
    assert len(rows) == 13 and rows["nominal"]["V100"] == document["statistics"]["all"]["V100"]
    nominal = rows["nominal"]
    for sign in (+2, -2):
        scaled = rows[f"S_K {sign:+d} %"]
        assert scaled["D90"] == pytest.approx(nominal["D90"] * (1 + sign / 100), rel=1e-9)
        for organ, value in scaled["D2cc"].items():
            assert value == pytest.approx(nominal["D2cc"][organ] * (1 + sign / 100), rel=1e-9)
    for case in ("dwells +2 mm along the channels", "implant -1 mm along z"):
        assert rows[case]["V100"] != nominal["V100"]
        assert all(math.isfinite(v) for v in rows[case]["D2cc"].values())


@pytest.mark.parametrize(
    ("extra", "flag"),
    [
        (["--mucosa-weight", "-1"], "--mucosa-weight"),
        (["--normal-weight", "nan"], "--normal-weight"),
        (["--modulation", "1.5"], "--modulation"),
        (["--prescription", "2e6"], "--prescription"),
        (["--step", "2"], "--step"),
        (["--calibration-date", "yesterday"], "--calibration-date"),
        (
            ["--calibration-date", "2026-12-02", "--treatment-date", "2026-12-01"],
            "--treatment-date",
        ),
        (["--treatment-date", "2026-12-32"], "--treatment-date"),
        (["--tip-offset", "16"], "--tip-offset"),
        (["--min-dwell-time", "1e5"], "--min-dwell-time"),
        (["--min-v100", "2"], "--min-v100"),
    ],
)
def test_bad_input_is_one_line_naming_the_option(planned, tmp_path, capsys, extra, flag):
    _, found = planned
    _, plan = found["implant-fig8"]
    out = tmp_path / "out"
    capsys.readouterr()
    code, _ = dose("implant-fig8", plan, out, *extra)
    error = capsys.readouterr().err.strip()
    assert code == 1 and "\n" not in error and error.startswith(f"ribbonplan dose: error: {flag}")
    assert not out.exists()
