"""Dwell positions, the ribbonplan/dwell-1 file, decay, the dose statistics and the files
``ribbonplan dose`` writes (the LP: test_dose_lp.py; the clinic's plans: test_dose_clinic.py)."""

from __future__ import annotations

import contextlib
import io
import json
import math

import nrrd
import numpy as np
import pytest

from ribbonplan.channels import plan_channels
from ribbonplan.cli import main
from ribbonplan.dose.decay import calibration
from ribbonplan.dose.dwells import (
    Delivery,
    Dwell,
    DwellPlan,
    candidate_positions,
    dose_at,
    dwell_plan_from_json,
    dwell_plan_to_json,
    read_dwell_plan,
    write_dwell_plan,
)
from ribbonplan.dose.grid import plan_dose_grid, write_nrrd
from ribbonplan.dose.optimize import Weights
from ribbonplan.dose.statistics import (
    conformity,
    cumulative_dvh,
    d2cc,
    dose_covering,
    dose_of_hottest,
    dose_statistics,
    homogeneity,
)
from ribbonplan.errors import InputError
from ribbonplan.evaluation.coverage import tumour_points
from ribbonplan.evaluation.dose import DoseOptions, candidate_dwells, check_options
from ribbonplan.io.plan import write_plan


def test_candidate_positions_on_a_polyline_at_the_step():
    line = np.array([[0.0, 0, 0], [0, 0, 4], [0, 3, 4], [0, 3, 30]])  # tip first
    arc, positions, directions = candidate_positions(line, 1.25, 10.0, 2.5)
    assert np.allclose(arc, [1.25, 3.75, 6.25, 8.75])
    assert np.allclose(positions, [[0, 0, 1.25], [0, 0, 3.75], [0, 2.25, 4], [0, 3, 5.75]])
    assert np.allclose(directions, [[0, 0, -1], [0, 0, -1], [0, -1, 0], [0, 0, -1]])
    arc, _, _ = candidate_positions(line, 2.5, 15.0, 2.5)  # the end itself is inside
    assert np.allclose(arc, [2.5, 5, 7.5, 10, 12.5, 15])
    arc, positions, _ = candidate_positions(line, 0.0, 0.0)  # no dwell segment: the tip
    assert np.allclose(arc, [0.0]) and np.allclose(positions, [[0, 0, 0]])
    with pytest.raises(InputError, match="step"):
        candidate_positions(line, 0.0, 5.0, 0.0)


@pytest.mark.parametrize("offset", [2.5, 4.5])
def test_candidate_dwells_lie_on_the_channels_inside_the_dwell_segment(fig8, offset):
    problem, plan = fig8
    listed = plan_channels(problem, plan, 0.0)
    dwells = candidate_dwells(problem, listed, 2.5, offset)
    channels = {(c.ribbon, c.index): c for c in listed}
    assert {(d.ribbon, d.channel) for d in dwells} == set(channels)
    for (ribbon, index), channel in channels.items():
        mine = [d for d in dwells if (d.ribbon, d.channel) == (ribbon, index)]
        assert [d.index for d in mine] == list(range(len(mine)))
        positions = np.array([d.position for d in mine])
        tip, length = channel.tip, problem.ribbon(ribbon).dwell_length
        tangent = -channel.frames[0, :3, 0]  # towards the tip
        from_tip = (positions - tip) @ -tangent
        expected = offset + 2.5 * np.arange(len(mine))
        assert np.allclose(from_tip, expected, atol=1e-6)
        assert from_tip[-1] <= length + 1e-6 and from_tip[-1] + 2.5 > length
        off_line = positions - tip - from_tip[:, None] * -tangent[None]
        assert np.allclose(off_line, 0.0, atol=1e-6)  # the dwell segment is straight
        assert np.allclose([d.direction for d in mine], tangent, atol=1e-9)
        if offset == channel.first_dwell_from_tip:
            assert np.allclose(positions[0], channel.dwell_points[0], atol=1e-6)


def test_a_tip_offset_longer_than_a_dwell_segment_is_refused(fig8):
    problem, plan = fig8
    channels = plan_channels(problem, plan, 0.0)
    with pytest.raises(InputError, match="tip_offset: 16 mm is longer than ribbon t2a"):
        candidate_dwells(problem, channels, 2.5, 16.0)


def _plan(times=(3.2, 0.0), delivered: bool = False) -> DwellPlan:
    dwells = tuple(
        Dwell("t2a", 0, i, (20.1, -4.3, 33.9 - 2.5 * i), (-0.207, 0.022, 0.978), t)
        for i, t in enumerate(times)
    )
    if not delivered:
        return DwellPlan("implant-fig8", "vs2000", 40700.0, 7.0, dwells)
    calibrated = calibration(41000.0, "2026-12-01", "2026-12-03T10:00", 73.83)
    strength = calibrated.treatment_air_kerma
    delivery = Delivery(2.5, 4.5, 0.1)
    return DwellPlan("implant-fig8", "vs2000", strength, 7.0, dwells, delivery, calibrated)


@pytest.mark.parametrize("delivered", [False, True])
def test_dwell_file_round_trip(tmp_path, delivered):
    plan = _plan(delivered=delivered)
    write_dwell_plan(plan, tmp_path / "dwells.json")
    document = json.loads((tmp_path / "dwells.json").read_text())
    assert document["format"] == "ribbonplan/dwell-1"
    assert ("delivery" in document) == ("calibration" in document) == delivered
    assert set(document["dwells"][0]) == {
        "ribbon",
        "channel",
        "index",
        "position",
        "direction",
        "time",
    }
    again = read_dwell_plan(tmp_path / "dwells.json")
    assert again == plan
    points = np.array([[25.0, -4.0, 33.0], [20.1, 5.7, 33.9]])
    assert np.allclose(dose_at(points, again), dose_at(points, plan))


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"format": "ribbonplan/dwell-2"}, "format"),
        ({"source": "nope"}, "source"),
        ({"air_kerma_strength": -1.0}, "air_kerma_strength"),
        ({"air_kerma_strength": 1e-300}, "air_kerma_strength: must be a number >= 1 in U"),
        ({"prescription": "7"}, "prescription"),
        ({"dwells": {}}, "dwells"),
        ({"dwells": [{"time": -1.0}]}, r"dwells\[0\].time"),
        ({"dwells": [{"time": math.inf}]}, r"dwells\[0\].time"),
        ({"dwells": [{"direction": [0, 0, 0]}]}, r"dwells\[0\].direction"),
        ({"dwells": [{"channel": -1}]}, r"dwells\[0\].channel"),
        ({"delivery": {"step": 0, "tip_offset": 1, "min_dwell_time": 0}}, r"delivery.step"),
        ({"delivery": [1]}, "delivery: must be an object"),
        ({"calibration": {"half_life_days": 73.83}}, "calibration.air_kerma_strength"),
        ({"air_kerma_strength": 40700.0}, "calibration.air_kerma_strength: decays to"),
    ],
)
def test_dwell_file_validation(change, field):
    document = dwell_plan_to_json(_plan((1.0,), delivered=True))
    for key, value in change.items():
        if key == "dwells" and isinstance(value, list):
            document["dwells"][0].update(value[0])
        else:
            document[key] = value
    with pytest.raises(InputError, match=field):
        dwell_plan_from_json(document)


def test_a_source_too_weak_to_give_a_dose_is_refused():
    with pytest.raises(InputError, match=r"^air_kerma: must be a number >= 1 in U, got 1e-300"):
        check_options(DoseOptions(air_kerma=1e-300))  # the LP would "optimize" it to 0 s
    decayed = DoseOptions(calibration_date="2016-01-01", treatment_date="2026-01-01")
    with pytest.raises(InputError, match=r"^treatment_date: the source has decayed to 5.19e-11 U"):
        check_options(decayed)  # 3653 days of Ir-192 from 40700 U


def test_unreadable_dwell_file(tmp_path):
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match="not JSON"):
        read_dwell_plan(tmp_path / "bad.json")
    with pytest.raises(InputError, match="cannot read"):
        read_dwell_plan(tmp_path / "missing.json")


def test_dose_at_follows_the_formula():
    plan = _plan((3600.0, 0.0))  # one hour of the first dwell
    point = np.array([plan.dwells[0].position]) + np.cross([0, 0, 1], plan.directions[0]) * 10
    point = point / 1.0
    from ribbonplan.dose import dose_rate_matrix, load_source

    rate = dose_rate_matrix(load_source("vs2000"), point, plan.positions[:1], plan.directions[:1])
    assert dose_at(point, plan) == pytest.approx(rate[0, 0] * 40700.0 / 100.0)


def test_decay_halves_the_strength_in_one_half_life():
    calibrated = calibration(40000.0, "2026-01-01", "2026-03-15T19:55:12", 73.83)
    assert calibrated.elapsed_days == pytest.approx(73.83)
    assert calibrated.treatment_air_kerma == pytest.approx(20000.0, rel=1e-9)
    same_day = calibration(40000.0, "2026-01-01", "2026-01-01", 73.83)
    assert same_day.treatment_air_kerma == 40000.0
    for bad, field in [
        (("2026-13-01", "2026-12-01"), "calibration_date"),
        (("2026-12-01", "soon"), "treatment_date"),
        (("2026-12-02", "2026-12-01"), "treatment_date: 2026-12-01 is before"),
        (("2026-12-01T00:00+00:00", "2026-12-02"), "UTC offset"),
    ]:
        with pytest.raises(InputError, match=field):
            calibration(40000.0, *bad, 73.83)


def test_statistics_of_a_known_array():
    dose = np.arange(1, 101, dtype=float)  # 1..100 Gy
    stats = dose_statistics(dose, 50.0, point_volume=2.0)["all"]
    assert stats["volume_cc"] == pytest.approx(0.2) and stats["V100_cc"] == pytest.approx(0.102)
    assert stats["V100"] == pytest.approx(0.51)  # 50..100
    assert stats["V150"] == pytest.approx(0.26) and stats["V200"] == pytest.approx(0.01)
    assert stats["D90"] == 11.0  # 90 points receive at least 11 Gy
    assert np.mean(dose >= stats["D90"]) >= 0.9 > np.mean(dose > stats["D90"])
    assert stats["D90"] == pytest.approx(np.percentile(dose, 10), abs=1.0)
    assert stats["D98"] == 3.0 and stats["mean"] == 50.5 and stats["max"] == 100.0
    labels = (dose > 50).astype(int)
    per = dose_statistics(dose, 50.0, labels, ["low", "high"])["tumours"]
    assert [t["name"] for t in per] == ["low", "high"]
    assert per[0]["V100"] == pytest.approx(0.02) and per[1]["V100"] == 1.0
    assert dose_covering(np.linspace(0, 1, 1001), 90) == pytest.approx(0.1)
    assert np.allclose(cumulative_dvh(dose, np.array([0.0, 50.0, 101.0])), [1.0, 0.51, 0.0])


def test_organ_volumes_and_indices_of_known_arrays():
    dose = np.arange(1, 3001, dtype=float)  # 3000 points of 1 mm^3: the hottest 2000 are >= 1001
    assert d2cc(dose, 1.0) == 1001.0
    assert d2cc(dose, 2.0) == 3000.0 - 250 + 1  # 8 mm^3 a point: the hottest 250
    assert math.isnan(d2cc(dose[:1999], 1.0))  # under 2 cm^3
    assert dose_of_hottest(dose, 1.0, 100.0) == 2901.0  # D0.1cc
    assert conformity(4.0, 5.0, 40.0) == pytest.approx(0.8 * 0.1)
    assert math.isnan(conformity(0.0, 0.0, 1.0))
    assert homogeneity(0.98, 0.38) == pytest.approx(0.6 / 0.98)


@pytest.fixture(scope="module")
def dose_run(fig8, tmp_path_factory):
    """``ribbonplan dose implant-fig8 PLAN --out DIR --json`` on the hand-built plan."""
    _, plan = fig8
    folder = tmp_path_factory.mktemp("dose")
    write_plan(plan, folder / "plan.json")
    out = folder / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(
            ["dose", "implant-fig8", str(folder / "plan.json"), "--out", str(out), "--json"]
        )
    return code, out, printed.getvalue()


def test_cli_writes_its_files(dose_run):
    code, out, printed = dose_run
    assert code == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["dose.json", "dvh.png", "dwells.json", "view.html"]
    page = (out / "view.html").read_text()
    assert '"type":"isosurface"' in page and "100% isodose (7 Gy)" in page
    assert (out / "dvh.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    document = json.loads(printed)
    assert document == json.loads((out / "dose.json").read_text())
    assert document["optimizer"]["status"] == "Optimal"
    assert document["source"] == "vs2000" and document["prescription"] == 7.0
    assert document["air_kerma_strength"] == 40700.0
    assert len(document["statistics"]["tumours"]) == 3
    assert document["optimizer"]["weights"] == vars(Weights())
    assert document["delivery"] == {"step": 2.5, "tip_offset": 4.5, "min_dwell_time": 0.1}
    assert document["calibration"] is None


def test_hand_built_plan_reaches_v100_95(dose_run):
    document = json.loads(dose_run[2])
    assert document["statistics"]["all"]["V100"] >= 0.95
    assert all(t["V100"] >= 0.9 for t in document["statistics"]["tumours"])


def test_dose_recomputed_from_dwells_json_alone(fig8, dose_run):
    """The statistics are those of the dwell file as written, to the last point."""
    problem, _ = fig8
    _, out, printed = dose_run
    document = json.loads(printed)
    dwells = read_dwell_plan(out / "dwells.json")
    assert dwells.total_time == pytest.approx(document["total_time"], rel=1e-12)
    dose = dose_at(tumour_points(problem), dwells)
    again = dose_statistics(dose, dwells.prescription)["all"]
    assert again["V100"] == document["statistics"]["all"]["V100"]
    assert again["D90"] == pytest.approx(document["statistics"]["all"]["D90"], rel=1e-12)
    times = dwells.times[dwells.times > 0]
    assert np.all(times >= 0.1) and dwells.delivery == Delivery(2.5, 4.5, 0.1)


def test_dose_grid_nrrd(fig8, dose_run, tmp_path):
    problem, _ = fig8
    dwells = read_dwell_plan(dose_run[1] / "dwells.json")
    grid = plan_dose_grid(problem, dwells)
    write_nrrd(tmp_path / "dose.nrrd", grid)
    data, fields = nrrd.read(str(tmp_path / "dose.nrrd"), index_order="F")  # (x, y, z)
    assert fields["type"] == "float" and fields["space"] == "right-anterior-superior"
    np.testing.assert_allclose(fields["space directions"], np.eye(3) * problem.coverage_grid)
    origin = np.asarray(fields["space origin"], dtype=float)
    assert data.shape == tuple(int(v) for v in fields["sizes"])
    probe = tumour_points(problem)[::500]
    i, j, k = np.rint((probe - origin) / problem.coverage_grid).astype(int).T
    assert np.allclose(data[i, j, k], dose_at(probe, dwells), rtol=1e-5)
    np.testing.assert_allclose(data, grid.dose, rtol=1e-6)


def test_view_with_dwells_shows_isodoses_and_refuses_another_scenarios(
    fig8, dose_run, tmp_path, capsys
):
    _, plan = fig8
    plan_file = write_plan(plan, tmp_path / "plan.json")
    dwells = dose_run[1] / "dwells.json"
    page = tmp_path / "v.html"
    view = ["view", "implant-fig8", str(plan_file), "--html", str(page), "--dwells", str(dwells)]
    assert main(view) == 0
    assert "150% isodose (10.5 Gy)" in page.read_text()
    foreign = dwell_plan_to_json(read_dwell_plan(dwells)) | {"scenario": "implant-crowded"}
    (tmp_path / "foreign.json").write_text(json.dumps(foreign))
    capsys.readouterr()
    assert main([*view[:-1], str(tmp_path / "foreign.json")]) == 1
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and "--dwells" in error and "implant-crowded" in error
