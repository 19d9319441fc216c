"""Scenario loading: every built-in scenario loads, every kind of bad input is named."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from ribbonplan.errors import ScenarioError, WorkLimitError
from ribbonplan.io.scenario import (
    builtin_scenarios,
    load_scenario,
    load_scenario_text,
    resolve_scenario_path,
)

SHARED_SCENARIOS = Path(__file__).resolve().parents[2] / "shared" / "scenarios"
PAPER_SCENARIOS = [
    "design-fig8",
    "design-oar",
    "homotopy",
    "implant-crowded",
    "implant-fig8",
    "implant-oar",
    "multi-ribbon",
    "narrow-passage",
    "no-obstacle",
    "two-walls",
]


def base_scenario() -> dict:
    """two-walls as plain data, to mutate."""
    return yaml.safe_load(resolve_scenario_path("two-walls").read_text())


def write(tmp_path: Path, data: dict, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data) if name.endswith(".json") else yaml.safe_dump(data))
    return path


def load_error(tmp_path: Path, data: dict) -> str:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(write(tmp_path, data))
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_builtins_are_the_paper_scenarios():
    assert builtin_scenarios() == sorted(PAPER_SCENARIOS)


def test_builtins_match_shared_copies():
    if not SHARED_SCENARIOS.is_dir():
        pytest.skip(f"no shared/ beside the checkout ({SHARED_SCENARIOS}); CI has one")
    shared = {path.stem: path for path in SHARED_SCENARIOS.glob("*.yaml")}
    assert set(builtin_scenarios()) == set(shared)
    for name in builtin_scenarios():
        assert resolve_scenario_path(name).read_text() == shared[name].read_text(), name


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_every_paper_scenario_loads(name):
    problem = load_scenario(name)
    assert problem.name == name
    assert problem.implant.mesh.is_watertight
    assert problem.extended_implant.is_watertight
    assert problem.extended_implant.volume > problem.implant.mesh.volume
    for ribbon in problem.ribbons:
        rotation = ribbon.start[:3, :3]
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        assert ribbon.width == pytest.approx(ribbon.channels * 2.5)


def test_implant_fig8_geometry():
    problem = load_scenario("implant-fig8")
    volume = math.pi * 25**2 * 70 + 2 / 3 * math.pi * 25**3
    assert problem.implant.mesh.volume == pytest.approx(volume, rel=1e-3)
    assert len(problem.ribbons) == 6 and len(problem.tumors) == 3
    assert problem.entry.kind == "disk" and problem.entry.radius == 25


def test_json_equals_yaml(tmp_path):
    data = base_scenario()
    from_json = load_scenario(write(tmp_path, data, "s.json"))
    from_yaml = load_scenario(write(tmp_path, data, "s.yaml"))
    assert from_json.scenario == from_yaml.scenario


def test_channels_override():
    problem = load_scenario("multi-ribbon", channels=1)
    assert [r.channels for r in problem.ribbons] == [1, 1, 1]
    assert problem.ribbons[0].width == pytest.approx(2.5)


def test_relative_mesh_path_and_union(tmp_path):
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box(extents=[60, 60, 110]).apply_translation([0, 0, 55]).export(
        tmp_path / "meshes" / "implant.stl"
    )
    data = base_scenario()
    data["implant"] = {
        "union": [
            {"mesh": {"path": "meshes/implant.stl"}},
            {"sphere": {"center": [0, 0, 110], "radius": 10}},
        ]
    }
    problem = load_scenario(write(tmp_path, data))
    box_volume = 60 * 60 * 110
    assert problem.implant.mesh.volume == pytest.approx(
        box_volume + 2 / 3 * math.pi * 1000, rel=2e-3
    )


def test_missing_mesh_names_path(tmp_path):
    data = base_scenario()
    data["obstacles"] = [{"mesh": {"path": "nowhere/wall.stl"}}]
    message = load_error(tmp_path, data)
    assert "obstacles[0].mesh.path" in message and "nowhere/wall.stl" in message
    assert "does not exist" in message


def test_unreadable_mesh(tmp_path):
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01 not a mesh at all")
    data = base_scenario()
    data["obstacles"] = [{"mesh": {"path": "junk.stl"}}]
    message = load_error(tmp_path, data)
    assert "obstacles[0].mesh.path" in message and "junk.stl" in message


def test_open_mesh_is_not_watertight(tmp_path):
    box = trimesh.creation.box(extents=[4, 4, 4])
    box.apply_translation([0, 0, 50])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2])
    open_box.export(tmp_path / "open.stl")
    data = base_scenario()
    data["obstacles"] = [{"mesh": {"path": "open.stl"}}]
    assert "not watertight" in load_error(tmp_path, data)


def mutate(change) -> dict:
    data = copy.deepcopy(base_scenario())
    change(data)
    return data


BAD_INPUTS = [
    ("unknown key", lambda d: d.update(colour="red"), ["colour", "unknown field"]),
    (
        "unknown nested key",
        lambda d: d["limits"].update(max_speed=1),
        ["limits.max_speed", "unknown field"],
    ),
    ("missing field", lambda d: d.pop("clearance"), ["clearance", "missing field"]),
    (
        "missing nested",
        lambda d: d["ribbons"][0]["start"].pop("tangent"),
        ["ribbons[0] (r1).start.tangent", "missing field"],
    ),
    ("nan", lambda d: d["limits"].update(max_step=float("nan")), ["limits.max_step", "finite"]),
    (
        "infinity",
        lambda d: d["ribbons"][0]["start"].update(position=[0, float("inf"), 95]),
        ["ribbons[0] (r1).start.position", "finite"],
    ),
    (
        "zero limit",
        lambda d: d["limits"].update(max_curvature=0),
        ["limits.max_curvature", "must be greater than 0"],
    ),
    (
        "negative size",
        lambda d: d["obstacles"][0]["box"].update(size=[34, -60, 4]),
        ["obstacles[0].box.size", "must be greater than or equal to 0.01, got -60"],
    ),
    (
        "negative clearance",
        lambda d: d.update(clearance=-1),
        ["clearance", "must be greater than or equal to 0"],
    ),
    ("zero channels", lambda d: d["ribbons"][0].update(channels=0), ["ribbons[0] (r1).channels"]),
    (
        "zero tangent",
        lambda d: d["ribbons"][0]["start"].update(tangent=[0, 0, 0]),
        ["ribbons[0] (r1).start.tangent", "zero length"],
    ),
    (
        "zero binormal",
        lambda d: d["ribbons"][0]["start"].update(binormal=[0, 0, 0]),
        ["ribbons[0] (r1).start.binormal", "zero length"],
    ),
    (
        "not perpendicular",
        lambda d: d["ribbons"][0]["start"].update(binormal=[0, 1, 0.1]),
        ["ribbons[0] (r1).start", "not perpendicular", "-0.0995"],
    ),
    (
        "two shape kinds",
        lambda d: d["obstacles"][0].update(sphere={"center": [0, 0, 0], "radius": 1}),
        ["obstacles[0]", "exactly one"],
    ),
    ("wrong units", lambda d: d.update(units="cm"), ["units", "'mm' expected"]),
    ("wrong format", lambda d: d.update(format="other/1"), ["format"]),
    (
        "duplicate names",
        lambda d: d["ribbons"].append(copy.deepcopy(d["ribbons"][0])),
        ["ribbons", "used twice"],
    ),
    ("no ribbons", lambda d: d.update(ribbons=[]), ["ribbons"]),
    (
        "entry off implant",
        lambda d: d["entry"]["rectangle"].update(center=[0, 0, -5]),
        ["entry.rectangle", "does not lie on the implant boundary"],
    ),
    (
        "entry too large",
        lambda d: d["entry"]["rectangle"].update(size=[80, 60]),
        ["entry.rectangle", "does not lie on the implant boundary"],
    ),
    (
        "entry normal inward",
        lambda d: d["entry"]["rectangle"].update(normal=[0, 0, 1]),
        ["entry.rectangle.normal", "out of the implant"],
    ),
    (
        "start outside",
        lambda d: d["ribbons"][0]["start"].update(position=[0, 0, 130]),
        ["ribbons[0] (r1).start", "outside the implant"],
    ),
    (
        "start near wall",
        lambda d: d["ribbons"][0]["start"].update(position=[0, 26.0, 95]),
        ["ribbons[0] (r1).start", "from the implant wall", "clearance 0.5"],
    ),
    (
        "start in obstacle",
        lambda d: d["ribbons"][0]["start"].update(position=[-13, 0, 64]),
        ["ribbons[0] (r1).start", "obstacles[0]"],
    ),
    (
        "overlapping dwell",
        lambda d: d["ribbons"].append(
            {
                **copy.deepcopy(d["ribbons"][0]),
                "name": "r2",
                "start": {
                    "position": [0.0, 3.0, 95.0],
                    "tangent": [0, 0, -1],
                    "binormal": [0, 1, 0],
                },
            }
        ),
        ["ribbons[1] (r2).start", "ribbons[0] (r1)"],
    ),
]


@pytest.mark.parametrize(
    ("label", "change", "expected"), BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS]
)
def test_bad_input_names_field_and_problem(tmp_path, label, change, expected):
    message = load_error(tmp_path, mutate(change))
    for fragment in expected:
        assert fragment in message, f"{label}: {fragment!r} not in {message!r}"


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="built-in"):
        load_scenario("no-such-scenario")


def test_invalid_yaml(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("format: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(path)


@pytest.mark.parametrize("name", ["implant-fig8", "two-walls"])
def test_entry_surface_distance_is_exact_below_its_reach(name):
    problem = load_scenario(name)
    entry, mesh = problem.entry, problem.implant.mesh
    rng = np.random.default_rng(0)
    # points of the entry plane, on the implant's face and up to a fifth beyond its edge
    scale = np.full(2, entry.radius) if entry.kind == "disk" else np.asarray(entry.half_size)
    a, b = (rng.uniform(-1.2, 1.2, (400, 2)) * scale).T
    points = entry.center + np.outer(a, entry.u) + np.outer(b, entry.v)
    exact = np.abs(trimesh.proximity.signed_distance(mesh, points))
    for reach in (0.05, 2.0):
        found = entry.surface_distance(mesh, points, reach)
        near = exact < reach
        assert np.allclose(found[near], exact[near], atol=1e-9) and np.all(found[~near] >= reach)


def test_scenario_text_loads_as_its_file_would(tmp_path, monkeypatch):
    text = resolve_scenario_path("no-obstacle").read_text()
    path = tmp_path / "not-yet" / "s.yaml"
    problem = load_scenario_text(text, path)
    assert problem.source == path and not path.parent.exists()
    path.parent.mkdir()
    path.write_text(text)
    assert load_scenario(path).scenario == problem.scenario
    with pytest.raises(ScenarioError, match=r"^ribbons\[0\] \(r1\)\.channels: must be greater"):
        load_scenario_text(text.replace("channels: 3", "channels: 0"), path)
    with pytest.raises(ScenarioError, match=r"^clearance: holds a non-finite"):
        load_scenario_text(text.replace("clearance: 0.5", "clearance: .inf"), path)
    monkeypatch.setattr("ribbonplan.io.scenario.MAX_TEXT_BYTES", 100)
    with pytest.raises(WorkLimitError, match=r"^ribbons: the scenario would be \d+ bytes, more "):
        load_scenario_text(text, path)
