"""The single-channel baselines (Garg et al.; ``ribbonplan`` and ``garg``): the derived
scenarios, and plans of them that the verifier and the coverage measure take unchanged."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from ribbonplan.cli import main
from ribbonplan.errors import ScenarioError
from ribbonplan.evaluation.baseline import (
    GARG_STEP_TWIST,
    GARG_TOTAL_TORSION,
    baseline_paths,
    derive_single_channel,
    garg_settings,
    plan_baseline,
    run_baseline,
    write_baseline,
    write_single_channel_scenario,
)
from ribbonplan.evaluation.coverage import coverage, tumour_points
from ribbonplan.geometry.ribbon import dwell_points
from ribbonplan.io.scenario import build_problem, load_scenario, resolve_scenario_path
from ribbonplan.parallel import map_ordered
from ribbonplan.planning.rrt import RRTSettings, entry_distance
from ribbonplan.planning.rrt.validity import MAX_HULL_ERROR
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED
from ribbonplan.tolerances import RRT_MARGIN, SINGLE_CHANNEL_MARGIN
from ribbonplan.verifier import verify_plan


@pytest.fixture(scope="module")
def fig8():
    return load_scenario("implant-fig8")


def test_derived_ribbons_sit_at_the_channels(fig8):
    document = derive_single_channel(fig8)
    ribbons = document["ribbons"]
    assert len(ribbons) == sum(spec.channels for spec in fig8.ribbons) == 36
    pitch, clearance = 2.5, 0.5
    single_pitch = pitch - clearance - SINGLE_CHANNEL_MARGIN
    assert document["channel"] == {"pitch": single_pitch, "thickness": 2.5}
    assert document["name"] == "implant-fig8-single"
    for spec, raw in zip(fig8.ribbons, fig8.scenario.ribbons, strict=True):
        group = [r for r in ribbons if r["name"].rsplit(".", 1)[0] == spec.name]
        assert [r["name"] for r in group] == [f"{spec.name}.{k}" for k in range(6)]
        binormal = spec.start[:3, 2]
        for k, ribbon in enumerate(group):
            offset = -(6 * pitch) / 2 + (k + 0.5) * pitch  # FORMATS.md, channel k
            expected = spec.start[:3, 3] + offset * binormal
            np.testing.assert_allclose(ribbon["start"]["position"], expected, atol=1e-12)
            assert ribbon["start"]["tangent"] == list(raw.start.tangent)
            assert ribbon["start"]["binormal"] == list(raw.start.binormal)
            assert ribbon["channels"] == 1 and ribbon["dwell_length"] == spec.dwell_length
    original = fig8.scenario.model_dump(mode="json", exclude_none=True)
    for key in ("implant", "entry", "obstacles", "tumors", "clearance", "limits", "weights"):
        assert document[key] == original[key]
    assert fig8.scenario.ribbons[0].channels == 6  # the loaded scenario is left alone


def test_derived_scenario_loads_with_the_same_dwell_points(fig8, tmp_path):
    path = write_single_channel_scenario(fig8, tmp_path / "out")
    assert path == tmp_path / "out" / "implant-fig8-single.yaml"
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]  # no temp file
    single = load_scenario(path)
    assert single.name == "implant-fig8-single" and len(single.ribbons) == 36
    assert all(spec.channels == 1 for spec in single.ribbons)
    assert single.ribbons[0].width == pytest.approx(2.5 - 0.5 - SINGLE_CHANNEL_MARGIN)
    before = np.vstack([dwell_points(spec) for spec in fig8.ribbons])
    after = np.vstack([dwell_points(spec) for spec in single.ribbons])
    np.testing.assert_allclose(after, before, atol=1e-12)
    np.testing.assert_array_equal(tumour_points(single), tumour_points(fig8))


def test_margin_zero_leaves_exactly_the_clearance(fig8):
    document = derive_single_channel(fig8, margin=0.0)
    assert document["channel"]["pitch"] == 2.0
    with pytest.raises(ValueError, match="no room"):
        derive_single_channel(fig8, margin=2.0)
    # The RRT needs more than its own margin beyond the clearance to leave a start.
    assert SINGLE_CHANNEL_MARGIN > RRT_MARGIN + MAX_HULL_ERROR


def test_mesh_paths_follow_the_output_folder(tmp_path):
    source = tmp_path / "source"
    (source / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=[4, 4, 4]).apply_translation([20, 20, 50]).export(
        source / "meshes" / "tumour.stl"
    )
    data = yaml.safe_load(resolve_scenario_path("multi-ribbon").read_text())
    data["tumors"] = [{"union": [{"mesh": {"path": "meshes/tumour.stl"}}]}]
    data["obstacles"] = [{"mesh": {"path": "meshes/tumour.stl"}}]
    (source / "scenario.yaml").write_text(yaml.safe_dump(data))
    problem = load_scenario(source / "scenario.yaml", channels=2)
    path = write_single_channel_scenario(problem, tmp_path / "elsewhere" / "out")
    written = yaml.safe_load(path.read_text())
    assert written["obstacles"][0]["mesh"]["path"] == "../../source/meshes/tumour.stl"
    single = load_scenario(path)
    assert len(single.ribbons) == 6 and len(single.obstacles) == 1
    np.testing.assert_array_equal(tumour_points(single), tumour_points(problem))
    absolute = derive_single_channel(problem)["tumors"][0]["union"][0]["mesh"]["path"]
    assert absolute == str((source / "meshes" / "tumour.stl").resolve())


def test_plan_baseline_needs_single_channels(fig8):
    with pytest.raises(ValueError, match="single-channel"):
        plan_baseline(fig8)


@pytest.mark.parametrize("order", ["farthest", "nearest"])
def test_planning_order_follows_the_distance_to_the_entry(fig8, tmp_path, order):
    single = load_scenario(write_single_channel_scenario(fig8, tmp_path))
    planned = plan_baseline(single, order=order, max_iterations=1)
    distance = {
        spec.name: float(entry_distance(single.entry, spec.start[:3, 3])) for spec in single.ribbons
    }
    along = [distance[name] for name in planned.rrt.order]
    assert along == sorted(along, reverse=order == "farthest")
    assert planned.plan.extra["stages"]["rrt"]["order"] == list(planned.rrt.order)


def test_baseline_plan_is_valid_and_measurable(tmp_path, capsys):
    problem = load_scenario("implant-fig8", channels=2)
    run = run_baseline(problem, tmp_path, order="farthest", seed=0, time_limit=5.0)
    assert (run.scenario_path, run.plan_path) == baseline_paths(problem, tmp_path)
    assert run.plan.status == SOLVED, [(r.name, r.status) for r in run.rrt.ribbons]
    assert len(run.plan.ribbons) == 12
    assert verify_plan(run.problem, run.plan).valid
    result = coverage(run.problem, run.plan)
    # Two channels per group, 3 dwell points each at dwell length 15 (t2*, t3*), 2 at 10 (t1*).
    assert result.dwell_points == 4 * 2 * 3 + 2 * 2 * 2
    assert result.tumour_points == len(tumour_points(problem))
    assert 0 < result.fraction(21.0)[0] <= 1
    # The files work with the commands unchanged.
    assert list(tmp_path.iterdir()) == []  # nothing written before write_baseline
    assert write_baseline(run) == (run.scenario_path, run.plan_path)
    assert load_scenario(run.scenario_path).scenario == run.problem.scenario
    assert main(["verify", str(run.scenario_path), str(run.plan_path)]) == 0
    capsys.readouterr()
    command = ["coverage", str(run.scenario_path), str(run.plan_path), "--eps", "21", "--json"]
    assert main(command) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["dwell_points"] == result.dwell_points
    assert report["coverage"][0]["fraction"] == pytest.approx(result.fraction(21.0)[0])


# ------------------------------------------------------------------------------- garg


def narrow_channels(pitch: float) -> Problem:
    """no-obstacle with 3 channels of ``pitch`` mm (thickness 2.5 mm)."""
    problem = load_scenario("no-obstacle")
    channel = problem.scenario.channel.model_copy(update={"pitch": pitch})
    return build_problem(problem.scenario.model_copy(update={"channel": channel}), None)


def test_garg_settings_are_plain_algorithm_1():
    settings = garg_settings(seed=3, order="nearest", max_iterations=100)
    defaults = RRTSettings()
    plain = {
        "connect_steps": 1,
        "goal_candidates": 1,
        "domain_radius": math.inf,
        "twist_aware": False,
        "restart_iterations": 0,
        "bridge_pairs": 0,
        "zero_probability": 0.0,
        "steer_probability": 0.0,
        "passage_bias": 0.0,
        "attempts": 1,
    }
    for name, value in plain.items():
        assert getattr(settings, name) == value != getattr(defaults, name), name
    changed = {
        f.name
        for f in fields(RRTSettings)
        if getattr(settings, f.name) != getattr(defaults, f.name)
    }
    assert changed == {*plain, "seed", "order", "max_iterations"}  # nothing else differs
    # Algorithm 1's own: 5% goal bias, K controls of which the closest to the target is kept.
    assert (
        settings.goal_bias == 0.05
        and settings.controls_per_extension == defaults.controls_per_extension
    )
    assert (settings.seed, settings.order, settings.max_iterations) == (3, "nearest", 100)
    with pytest.raises(ValueError, match="total torsion"):
        garg_settings(max_iterations=10**6)


def test_garg_channels_are_full_width_and_never_below_the_lumen(fig8):
    lumen = fig8.scenario.printing.lumen
    assert derive_single_channel(fig8, method="garg")["channel"] == {"pitch": 2.5, "thickness": 2.5}
    narrow = derive_single_channel(narrow_channels(1.2), method="garg")
    assert narrow["channel"] == {"pitch": lumen, "thickness": lumen} and lumen > 1.2


def test_garg_limits_leave_torsion_free(fig8):
    limits = derive_single_channel(fig8, method="garg")["limits"]
    original = fig8.scenario.limits
    for key in ("max_step", "max_curvature", "max_total_curvature"):
        assert limits[key] == getattr(original, key)
    assert limits["max_torsion"] * original.max_step == pytest.approx(GARG_STEP_TWIST)
    # Never binding: every twist of the tree's at most max_iterations steps stays below it.
    assert limits["max_total_torsion"] == GARG_TOTAL_TORSION > 50_000 * GARG_STEP_TWIST


def test_garg_dwell_segments_are_spaced_around_the_group_pose(tmp_path):
    problem = load_scenario("implant-fig8", channels=3)
    single = load_scenario(write_single_channel_scenario(problem, tmp_path, method="garg"))
    assert single.name == "implant-fig8-garg" and len(single.ribbons) == 18
    spacing = 2.5 + 0.5 + SINGLE_CHANNEL_MARGIN
    for spec in problem.ribbons:
        group = [s for s in single.ribbons if s.name.rsplit(".", 1)[0] == spec.name]
        positions = np.array([s.start[:3, 3] for s in group])
        np.testing.assert_allclose(positions.mean(axis=0), spec.start[:3, 3], atol=1e-9)
        gaps = np.diff(positions, axis=0)
        np.testing.assert_allclose(gaps, np.tile(spacing * spec.start[:3, 2], (2, 1)), atol=1e-9)
        for s in group:
            np.testing.assert_allclose(s.start[:3, :3], spec.start[:3, :3], atol=1e-9)


def test_garg_groups_that_do_not_fit_fail_to_load(tmp_path, capsys):
    problem = load_scenario("implant-fig8", channels=6)  # 6 x 3.25 mm does not fit beside t2a
    with pytest.raises(ScenarioError, match="overlaps"):
        run_baseline(problem, tmp_path, method="garg", max_iterations=1)
    command = ["baseline", "implant-fig8", "--channels", "6", "--method", "garg"]
    assert main([*command, "--out", str(tmp_path), "-q"]) == 1
    assert "--method garg: the single channels do not fit" in capsys.readouterr().err


def near_the_entry(tmp_path) -> Path:
    """no-obstacle with one channel 20 mm above the entry, as a file: plain
    Algorithm 1's uniform controls spend the total curvature bound within a few tens of
    steps, so a farther start is rarely reached (see the docs' protocol section)."""
    data = yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())
    data["ribbons"][0].update(channels=1, dwell_length=0)
    data["ribbons"][0]["start"]["position"] = [-10.0, 0.0, 20.0]
    path = tmp_path / "near.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_garg_plan_passes_verify_against_its_own_scenario(tmp_path, capsys):
    problem = load_scenario(near_the_entry(tmp_path))
    run = run_baseline(
        problem, tmp_path, seed=0, time_limit=math.inf, max_iterations=3000, method="garg"
    )
    assert run.plan.status == SOLVED, [(r.name, r.status) for r in run.rrt.ribbons]
    assert (run.scenario_path, run.plan_path) == baseline_paths(problem, tmp_path, "garg")
    for ribbon in run.rrt.ribbons:  # plain Algorithm 1: one node per iteration, no restart
        stats = ribbon.extra["rrt"]
        assert stats["tree_size"] <= stats["iterations"] + 1 and stats["restarts"] == 0
    twists = np.abs(np.concatenate([r.steps[:, 2] for r in run.plan.ribbons]))
    ribbon_bound = problem.limits.max_torsion * problem.limits.max_step
    assert ribbon_bound < twists.max() <= GARG_STEP_TWIST  # torsion free: beyond a ribbon's
    write_baseline(run)
    assert main(["verify", str(run.scenario_path), str(run.plan_path)]) == 0
    capsys.readouterr()


def test_protocol_reports_groups_that_do_not_fit_whatever_the_workers():
    from benchmarks.paper.protocol import ProtocolTask, protocol_task

    tasks = [ProtocolTask("implant-fig8", c, "garg", "farthest", 0, False) for c in (6, 7)]
    serial = map_ordered(protocol_task, tasks, workers=1)
    assert [r["fits"] for r in serial] == [False, False]
    assert "overlaps" in serial[0]["reason"] and serial[0]["channels"] == 6
    assert map_ordered(protocol_task, tasks, workers=2) == serial


def test_the_ablation_lifts_only_the_total_curvature_bound_and_never_to_a_binding_one(tmp_path):
    from benchmarks.paper.constants import LIFTED_TOTAL_CURVATURE
    from benchmarks.paper.protocol import lift_total_curvature

    problem = load_scenario("implant-fig8", channels=1)
    path = write_single_channel_scenario(problem, tmp_path, method="garg")
    before = load_scenario(path).limits
    lift_total_curvature(path, 20000)
    after = load_scenario(path).limits
    assert after.max_total_curvature == LIFTED_TOTAL_CURVATURE
    assert after.model_dump(exclude={"max_total_curvature"}) == before.model_dump(
        exclude={"max_total_curvature"}
    )
    per_step = after.max_curvature * after.max_step
    with pytest.raises(ValueError, match="could reach the lifted"):
        lift_total_curvature(path, math.ceil(LIFTED_TOTAL_CURVATURE / per_step))
