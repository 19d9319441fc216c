"""Dwell positions, the ribbonplan/dwell-1 file, the dwell-time LP, the dose statistics and
``ribbonplan dose``."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math

import nrrd
import numpy as np
import pytest
from scipy.optimize import linprog

from ribbonplan.channels import plan_channels
from ribbonplan.cli import main
from ribbonplan.dose.dwells import (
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
from ribbonplan.dose.optimize import Weights, differences, optimize_dwell_times, shell_points
from ribbonplan.dose.statistics import cumulative_dvh, d2cc, dose_covering, dose_statistics
from ribbonplan.errors import InputError
from ribbonplan.evaluation.coverage import tumour_points
from ribbonplan.evaluation.dose import (
    candidate_dwells,
    neighbour_pairs,
    organ_points,
    organ_statistics,
    plan_dose,
)
from ribbonplan.io.plan import write_plan
from ribbonplan.schema import Scenario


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


def test_candidate_dwells_lie_on_the_channels_inside_the_dwell_segment(fig8):
    problem, plan = fig8
    dwells = candidate_dwells(problem, plan, 2.5)
    channels = {(c.ribbon, c.index): c for c in plan_channels(problem, plan, 0.0)}
    assert {(d.ribbon, d.channel) for d in dwells} == set(channels)
    for (ribbon, index), channel in channels.items():
        mine = [d for d in dwells if (d.ribbon, d.channel) == (ribbon, index)]
        assert [d.index for d in mine] == list(range(len(mine)))
        positions = np.array([d.position for d in mine])
        tip, length = channel.tip, problem.ribbon(ribbon).dwell_length
        tangent = -channel.frames[0, :3, 0]  # towards the tip
        from_tip = (positions - tip) @ -tangent
        expected = channel.first_dwell_from_tip + 2.5 * np.arange(len(mine))
        assert np.allclose(from_tip, expected, atol=1e-6)
        assert from_tip[-1] <= length + 1e-6 and from_tip[-1] + 2.5 > length
        off_line = positions - tip - from_tip[:, None] * -tangent[None]
        assert np.allclose(off_line, 0.0, atol=1e-6)  # the dwell segment is straight
        assert np.allclose([d.direction for d in mine], tangent, atol=1e-9)
        assert np.allclose(positions[0], channel.dwell_points[0], atol=1e-6)


def _plan(times=(3.2, 0.0)) -> DwellPlan:
    dwells = tuple(
        Dwell("t2a", 0, i, (20.1, -4.3, 33.9 - 2.5 * i), (-0.207, 0.022, 0.978), t)
        for i, t in enumerate(times)
    )
    return DwellPlan("implant-fig8", "vs2000", 40700.0, 7.0, dwells)


def test_dwell_file_round_trip(tmp_path):
    plan = _plan()
    write_dwell_plan(plan, tmp_path / "dwells.json")
    document = json.loads((tmp_path / "dwells.json").read_text())
    assert document["format"] == "ribbonplan/dwell-1"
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
        ({"prescription": "7"}, "prescription"),
        ({"dwells": {}}, "dwells"),
        ({"dwells": [{"time": -1.0}]}, r"dwells\[0\].time"),
        ({"dwells": [{"time": math.inf}]}, r"dwells\[0\].time"),
        ({"dwells": [{"direction": [0, 0, 0]}]}, r"dwells\[0\].direction"),
        ({"dwells": [{"channel": -1}]}, r"dwells\[0\].channel"),
    ],
)
def test_dwell_file_validation(change, field):
    document = dwell_plan_to_json(_plan((1.0,)))
    for key, value in change.items():
        if key == "dwells" and isinstance(value, list):
            document["dwells"][0].update(value[0])
        else:
            document[key] = value
    with pytest.raises(InputError, match=field):
        dwell_plan_from_json(document)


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


def test_statistics_of_a_known_array():
    dose = np.arange(1, 101, dtype=float)  # 1..100 Gy
    stats = dose_statistics(dose, 50.0)["all"]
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


def test_lp_on_a_toy_problem():
    a = np.array([[1.0, 0.1], [0.1, 1.0], [0.5, 0.5]])  # Gy/s of two dwells at three points
    result = optimize_dwell_times(a, np.zeros((0, 2)), 7.0)
    assert result.success and np.all(result.times >= 0)
    assert np.all(a @ result.times >= 7.0 - 1e-6)
    assert result.times.sum() < 20.0


@pytest.mark.parametrize("modulated", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_the_dual_lp_gives_the_primal_optimum(seed, modulated):
    """The times read off the dual LP reach the optimum of the primal LP of the module
    docstring, solved directly with its slacks: one per point and, with the modulation term,
    one difference variable per pair of neighbouring dwells (strong duality)."""
    rng = np.random.default_rng(seed)
    n_t, n_s, m = 30, 20, 8
    a, b = rng.uniform(0.1, 1.0, (n_t, m)), rng.uniform(0.0, 0.6, (n_s, m))
    pairs = np.array([(0, 1), (1, 2), (2, 3), (4, 5), (5, 6), (6, 7)])  # two channels
    w = Weights(modulation=0.05 if modulated else 0.0)
    result = optimize_dwell_times(a, b, 1.0, w, neighbours=pairs)
    t_ref = 1.0 / a.mean()
    step = differences(pairs, m) if modulated else np.zeros((0, m))
    k, zeros = len(step), np.zeros
    cost = np.concatenate(
        [np.full(m, w.time), np.full(n_t, w.under / n_t), np.full(n_t, w.hot / n_t),
         np.full(n_s, w.shell / n_s), np.full(k, w.modulation)]
    )  # fmt: skip
    rows = np.block(  # variables: tau, under, hot, shell slacks, differences
        [
            [-a * t_ref, -np.eye(n_t), zeros((n_t, n_t)), zeros((n_t, n_s)), zeros((n_t, k))],
            [a * t_ref, zeros((n_t, n_t)), -np.eye(n_t), zeros((n_t, n_s)), zeros((n_t, k))],
            [b * t_ref, zeros((n_s, 2 * n_t)), -np.eye(n_s), zeros((n_s, k))],
            [step, zeros((k, 2 * n_t + n_s)), -np.eye(k)],
            [-step, zeros((k, 2 * n_t + n_s)), -np.eye(k)],
        ]
    )
    levels = np.concatenate(
        [np.full(n_t, -1.0), np.full(n_t, w.hot_level), np.full(n_s, 1.0), zeros(2 * k)]
    )
    primal = linprog(cost, A_ub=rows, b_ub=levels, bounds=(0, None), method="highs")
    assert result.success and result.objective == pytest.approx(primal.fun, rel=1e-7)
    tau = result.times / t_ref
    value = (
        w.time * tau.sum()
        + w.under / n_t * np.maximum(1 - a @ tau * t_ref, 0).sum()
        + w.hot / n_t * np.maximum(a @ tau * t_ref - w.hot_level, 0).sum()
        + w.shell / n_s * np.maximum(b @ tau * t_ref - 1.0, 0).sum()
        + w.modulation * np.abs(step @ tau).sum()
    )
    assert value == pytest.approx(primal.fun, rel=1e-7)


def test_modulation_spreads_the_times_along_each_channel(fig8):
    problem, plan = fig8
    free, spread = (plan_dose(problem, plan, weights=Weights(modulation=w)) for w in (0, 1e-3))
    pairs = neighbour_pairs(free.dwells.dwells)
    assert len(pairs) == len(free.dwells.dwells) - len(plan_channels(problem, plan, 1.0))
    for a, b in pairs:
        first, second = free.dwells.dwells[a], free.dwells.dwells[b]
        assert (first.ribbon, first.channel, first.index + 1) == (
            second.ribbon, second.channel, second.index
        )  # fmt: skip
    times = [result.dwells.times for result in (free, spread)]
    variation = [np.abs(t[pairs[:, 0]] - t[pairs[:, 1]]).sum() / t.sum() for t in times]
    assert variation[1] < 0.1 * variation[0]
    assert np.count_nonzero(times[1]) > 2 * np.count_nonzero(times[0])
    assert spread.statistics["all"]["V100"] > 0.95 and spread.weights.modulation == 1e-3
    with pytest.raises(ValueError, match="distinct dwell indices"):
        differences([(0, 0)], 3)
    with pytest.raises(ValueError, match="below 3"):
        differences([(1, 3)], 3)


def test_cli_modulation_dose_recomputed_from_its_dwells_json(fig8, tmp_path):
    problem, plan = fig8
    write_plan(plan, tmp_path / "plan.json")
    out = tmp_path / "out"
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["dose", "implant-fig8", str(tmp_path / "plan.json"), "--out", str(out),
                     "--modulation", "0.001"])  # fmt: skip
    assert code == 0
    document = json.loads((out / "dose.json").read_text())
    assert document["optimizer"]["weights"]["modulation"] == 0.001
    dwells = read_dwell_plan(out / "dwells.json")
    again = dose_statistics(dose_at(tumour_points(problem), dwells), dwells.prescription)["all"]
    assert again["V100"] == pytest.approx(document["statistics"]["all"]["V100"], abs=1e-3)
    assert again["D90"] == pytest.approx(document["statistics"]["all"]["D90"], rel=1e-4)
    assert document["active_dwells"] > 20  # spread along the loaded channels


def test_shell_points_are_a_shell():
    tumour = np.argwhere(np.ones((3, 3, 3))) * 1.0
    shell = shell_points(tumour, 1.0, 1.0)
    assert len(shell) == 54 and not set(map(tuple, shell)) & set(map(tuple, tumour))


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
    assert document["optimizer"]["status"] == 0
    assert document["source"] == "vs2000" and document["prescription"] == 7.0
    assert document["air_kerma_strength"] == 40700.0
    assert len(document["statistics"]["tumours"]) == 3
    assert document["optimizer"]["weights"] == dataclasses.asdict(Weights())


def test_hand_built_plan_reaches_v100_95(dose_run):
    document = json.loads(dose_run[2])
    assert document["statistics"]["all"]["V100"] >= 0.95
    assert all(t["V100"] >= 0.9 for t in document["statistics"]["tumours"])


def test_dose_recomputed_from_dwells_json_alone(fig8, dose_run):
    problem, _ = fig8
    _, out, printed = dose_run
    document = json.loads(printed)
    dwells = read_dwell_plan(out / "dwells.json")
    assert dwells.total_time == pytest.approx(document["total_time"], rel=1e-9)
    dose = dose_at(tumour_points(problem), dwells)
    again = dose_statistics(dose, dwells.prescription)["all"]
    assert again["V100"] == pytest.approx(document["statistics"]["all"]["V100"], abs=1e-3)
    assert again["D90"] == pytest.approx(document["statistics"]["all"]["D90"], rel=1e-4)


@pytest.mark.parametrize(
    ("option", "value"),
    [("--prescription", "-7"), ("--prescription", "nan"), ("--air-kerma", "0"),
     ("--step", "0"), ("--source", "nope"), ("--modulation", "-1"), ("--modulation", "inf")],
)  # fmt: skip
def test_cli_bad_option_is_one_line(tmp_path, capsys, option, value):
    out = tmp_path / "out"
    code = main(["dose", "implant-fig8", str(tmp_path / "missing.json"), "--out", str(out),
                 option, value])  # fmt: skip
    error = capsys.readouterr().err.strip()
    assert code == 1
    assert "\n" not in error and option in error
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_d2cc_of_a_known_array():
    dose = np.arange(1, 3001, dtype=float)  # 3000 points of 1 mm^3: the hottest 2000 are >= 1001
    assert d2cc(dose, 1.0) == 1001.0
    assert d2cc(dose, 2.0) == 3000.0 - 250 + 1  # 8 mm^3 a point: the hottest 250
    assert math.isnan(d2cc(dose[:1999], 1.0))  # under 2 cm^3


def test_organs_at_risk(fig8, dose_run, tmp_path):
    problem, _ = fig8
    document = problem.scenario.model_dump(mode="json", exclude_none=True)
    document["organs"] = [
        {"name": "rectum", "shape": {"sphere": {"center": [0, 0, -15], "radius": 10}}, "d2cc": 5.0},
        {"name": "tiny", "shape": {"sphere": {"center": [0, 40, 40], "radius": 2}}},
    ]
    organs_problem = dataclasses.replace(problem, scenario=Scenario.model_validate(document))
    dwells = read_dwell_plan(dose_run[1] / "dwells.json")
    rectum, tiny = organ_statistics(organs_problem, dwells)
    assert rectum["name"] == "rectum" and rectum["limit_D2cc"] == 5.0
    assert rectum["volume_cc"] == pytest.approx(4 / 3 * math.pi, rel=0.02)
    points = organ_points(organs_problem)[0][1]
    assert np.all(np.linalg.norm(points - [0, 0, -15], axis=1) < 10)
    dose = np.sort(dose_at(points, dwells))[::-1]
    assert rectum["D2cc"] == pytest.approx(dose[1999])
    assert rectum["within_limit"] == (rectum["D2cc"] <= 5.0)
    assert math.isnan(tiny["D2cc"]) and tiny["within_limit"] is None
    with pytest.raises(ValueError, match="d2cc"):
        document["organs"][0]["d2cc"] = -1.0
        Scenario.model_validate(document)


def test_an_organ_limit_is_penalised_in_the_lp(fig8, dose_run):
    """An organ with a D2cc limit between the ribbons: the LP trades coverage for its dose."""
    problem, plan = fig8
    document = problem.scenario.model_dump(mode="json", exclude_none=True)
    organ = {"name": "urethra", "shape": {"sphere": {"center": [0, 0, 20], "radius": 8}}}
    document["organs"] = [organ | {"d2cc": 4.0}]
    limited = dataclasses.replace(problem, scenario=Scenario.model_validate(document))
    unpenalised = organ_statistics(limited, read_dwell_plan(dose_run[1] / "dwells.json"))[0]
    result = plan_dose(limited, plan)
    penalised = result.organs[0]
    assert unpenalised["D2cc"] > 10.0 and penalised["D2cc"] < 0.5 * unpenalised["D2cc"]
    assert penalised["within_limit"] == (penalised["D2cc"] <= 4.0)
    assert result.optimized.success and 0.8 < result.statistics["all"]["V100"] < 0.98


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
