"""Exports of a plan: STL solids loaded back with trimesh, 3D Slicer markups, channels.csv,
atomic output folders and the ``export`` command."""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from ribbonplan.channels import plan_channels
from ribbonplan.cli import main
from ribbonplan.errors import InputError
from ribbonplan.exporters import PAST_ENTRY, ExportOptions, export_plan
from ribbonplan.exporters import bundle as export_module
from ribbonplan.exporters.slicer import MARKUPS_SCHEMA
from ribbonplan.exporters.stl import LUMEN_SIDES, PLANE_GAP, corner_radius, off_the_plane
from ribbonplan.exporters.table import COLUMNS as CHANNEL_COLUMNS
from ribbonplan.geometry.ribbon import dwell_points
from ribbonplan.io.plan import read_plan, write_plan
from ribbonplan.io.scenario import (
    build_problem,
    load_scenario,
    parse_scenario,
    resolve_scenario_path,
)
from ribbonplan.printing import profile_with
from ribbonplan.schema import Printing
from ribbonplan.status import FAILED
from ribbonplan.testing import plan_of, steps_to_entry
from ribbonplan.verifier import verify_plan

LUMEN = Printing().lumen  # the default profile's: 1.75 mm for a 1.65 mm catheter
DATA = Path(__file__).parent / "data"
SLICER_FILES = 37  # 36 channel curves and the dwell point list


def polygon_area(diameter: float) -> float:
    """Cross-section area (mm^2) of a lumen of the given diameter."""
    radius = corner_radius(diameter)
    return LUMEN_SIDES * radius**2 * math.sin(2 * math.pi / LUMEN_SIDES) / 2


@pytest.fixture(scope="module")
def channels(fig8):
    problem, plan = fig8
    return plan_channels(problem, plan, corner_radius(LUMEN))


def load(report, name: str) -> trimesh.Trimesh:
    mesh = trimesh.load_mesh(report.path(name))
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


def test_every_output_is_written(exported):
    names = {path.name for path in exported.out_dir.iterdir()}
    assert names == {
        "implant_with_channels.stl",
        "channels.stl",
        "ribbons.stl",
        "slicer",
        "channels.csv",
        "view.html",
        "view.png",
        "entry_map.svg",
        "entry_map.png",
    }
    assert len(list((exported.out_dir / "slicer").iterdir())) == SLICER_FILES
    assert all(path.is_file() for path in exported.files)
    assert exported.channels == 36 and exported.skipped == ()
    # Nothing is left behind in the parent folder (the staging folder is gone).
    assert [p.name for p in exported.out_dir.parent.iterdir()] == [exported.out_dir.name]


def test_lumens_are_watertight_tubes_of_the_right_volume(exported, channels):
    lumens = load(exported, "channels.stl")
    assert lumens.is_watertight and lumens.is_winding_consistent
    assert lumens.body_count == len(channels)  # pitch 2.5 > D: the lumens do not touch
    # Each lumen is the polygon swept along its centre line (Pappus), flat end caps.
    lengths = [np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum() for c in channels]
    assert lumens.volume == pytest.approx(polygon_area(LUMEN) * sum(lengths), rel=2e-3)
    assert lumens.volume == pytest.approx(exported.lumen_volume, rel=1e-4)


def test_implant_with_channels_is_printable(exported, fig8, channels):
    problem, _ = fig8
    printed = load(exported, "implant_with_channels.stl")
    assert printed.is_watertight and printed.is_winding_consistent
    assert printed.body_count == 1
    assert printed.euler_number == 2  # blind holes: still a sphere topologically
    implant = problem.implant.mesh.volume
    assert exported.implant_volume == pytest.approx(implant)
    assert printed.volume == pytest.approx(exported.printed_volume, rel=1e-5)
    # What was removed is the lumens inside the implant: area times catheter length.
    inside = polygon_area(LUMEN) * sum(c.length for c in channels)
    assert implant - printed.volume - exported.engraved_volume == pytest.approx(inside, rel=3e-3)
    assert exported.removed_volume < exported.lumen_volume < implant


def test_channels_are_open_from_the_tip_out_through_the_entry_face(exported, fig8, channels):
    problem, _ = fig8
    printed = load(exported, "implant_with_channels.stl")
    # The centre lines run through empty space (the tips, which lie on the end caps, nudged
    # 0.01 mm into the channel).
    tips = np.stack([c.tip + 0.01 * c.frames[0, :3, 0] for c in channels])
    centre_lines = np.vstack([tips, *[c.points[1:] for c in channels]])
    assert not printed.contains(centre_lines).any()
    # The walls between neighbouring channels (half a pitch from each centre line) remain.
    walls = np.vstack([c.frames[1:-2, :3, 3] + 1.25 * c.frames[1:-2, :3, 2] for c in channels])
    walls = walls[problem.implant.mesh.contains(walls)]
    assert len(walls) > 1000 and printed.contains(walls).all()
    # Rays from 2 mm outside the entry face, back along each channel's last tangent, enter
    # the channel: the plain implant stops them at the face, the printed one does not.
    tangent = np.stack([c.frames[-1, :3, 0] for c in channels])
    origins = np.stack([c.entry for c in channels]) + 2.0 * problem.entry.normal
    face = 2.0 / (tangent @ problem.entry.normal)
    for mesh, first_hit in ((problem.implant.mesh, face), (printed, face + 5.0)):
        locations, rays, _ = mesh.ray.intersects_location(origins, -tangent)
        distance = np.full(len(channels), np.inf)
        np.minimum.at(distance, rays, np.linalg.norm(locations - origins[rays], axis=1))
        if mesh is printed:
            assert np.all(distance > first_hit)
        else:
            np.testing.assert_allclose(distance, first_hit, atol=1e-3)


def test_lumens_reach_past_the_entry_plane(fig8, channels):
    problem, _ = fig8
    for channel in channels:
        end = channel.frames[-1]
        angle = 2 * np.pi * np.arange(LUMEN_SIDES) / LUMEN_SIDES
        rim = end[:3, 3] + corner_radius(LUMEN) * (
            np.cos(angle)[:, None] * end[:3, 1] + np.sin(angle)[:, None] * end[:3, 2]
        )
        assert problem.entry.plane_offset(rim).min() >= PAST_ENTRY - 1e-9
        np.testing.assert_allclose(problem.entry.plane_offset(channel.entry), 0, atol=1e-9)


def test_ribbon_solids(exported, fig8):
    problem, plan = fig8
    ribbons = load(exported, "ribbons.stl")
    assert ribbons.is_watertight and ribbons.body_count == len(plan.ribbons)
    expected = sum(
        spec.width * spec.thickness * (spec.dwell_length + ribbon.steps[:, 0].sum())
        for spec, ribbon in zip(problem.ribbons, plan.ribbons, strict=True)
    )
    assert ribbons.volume == pytest.approx(expected, rel=2e-3)


def test_thinnest_walls(exported, fig8, channels):
    problem, _ = fig8
    walls = exported.walls
    radius = corner_radius(LUMEN)
    # Neighbouring channels of a ribbon are one pitch apart.
    assert walls.between_lumens == pytest.approx(2.5 - 2 * radius, abs=1e-3)
    ribbon = walls.between_where.split("[")[0]
    assert walls.between_where.count(ribbon) == 2
    # Each ribbon keeps the clearance from the wall, and a lumen lies inside its ribbon.
    assert walls.to_outside >= problem.clearance + 1.25 - radius - 0.01
    # An independent check of the worst channel with trimesh's closest points.
    worst = next(c for c in channels if c.label == walls.outside_where)
    inside = worst.points[problem.entry.plane_offset(worst.points) < 0]
    dense = np.vstack([np.linspace(a, b, 11) for a, b in itertools.pairwise(inside)])
    _, distance, _ = trimesh.proximity.closest_point(problem.extended_implant, dense)
    assert distance.min() - radius == pytest.approx(walls.to_outside, abs=2e-3)


def test_channel_table(exported, fig8, channels):
    problem, _ = fig8
    with exported.path("channels.csv").open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 36
    assert list(rows[0]) == list(CHANNEL_COLUMNS)
    assert [int(row["number"]) for row in rows] == list(range(1, 37))
    for row, channel in zip(rows, channels, strict=True):
        spec = problem.ribbon(row["ribbon"])
        k = int(row["channel_in_ribbon"])
        assert (row["ribbon"], k, row["label"]) == (channel.ribbon, channel.index, channel.label)
        entry = np.array([float(row[f"entry_{a}"]) for a in "xyz"])
        tip = np.array([float(row[f"tip_{a}"]) for a in "xyz"])
        assert abs(problem.entry.plane_offset(entry)) < 1e-4
        assert problem.entry.inside_margin(entry) > 0
        tip_expected = spec.start[:3, 3] - spec.dwell_length * spec.start[:3, 0]
        tip_expected = tip_expected + spec.channel_offsets()[k] * spec.start[:3, 2]
        np.testing.assert_allclose(tip, tip_expected, atol=1e-4)
        # At least the straight distance, and the dwell segment is part of it.
        length = float(row["length_mm"])
        assert length >= np.linalg.norm(tip - entry) - 1e-3
        assert length > spec.dwell_length
        # No transfer tube given: the lengths are measured from the entry face.
        assert float(row["transfer_tube_mm"]) == 0.0
        assert float(row["inner_length_mm"]) == pytest.approx(length, abs=1e-4)
        first = float(row["first_dwell_from_tip_mm"])
        assert float(row["effective_length_mm"]) == pytest.approx(length - first, abs=2e-4)
        points = np.array([p.split() for p in row["dwell_points"].split(";")], dtype=float)
        assert len(points) == int(row["dwell_count"])
        expected = dwell_points(spec).reshape(spec.channels, -1, 3)[k]
        np.testing.assert_allclose(points, expected, atol=1e-4)
        distances = np.array(row["dwell_from_tip_mm"].split(";"), dtype=float)
        np.testing.assert_allclose(distances, np.linalg.norm(points - tip, axis=1), atol=1e-3)


def assert_markups_schema(data: dict) -> None:
    """The constraints of Slicer's markups schema v1.0.3 on the fields we write (types, enums,
    array sizes, colour ranges); jsonschema itself is not a dependency."""
    assert data["@schema"] == MARKUPS_SCHEMA and isinstance(data["markups"], list)
    for markup in data["markups"]:
        assert markup["type"] in ("Fiducial", "Line", "Angle", "Curve", "ClosedCurve", "Plane")
        assert isinstance(markup["name"], str) and isinstance(markup["labelFormat"], str)
        assert markup["coordinateSystem"] in ("LPS", "RAS")
        assert markup["coordinateUnits"] in ("mm", "um")
        for key in ("locked", "fixedNumberOfControlPoints"):
            assert isinstance(markup[key], bool)
        for point in markup["controlPoints"]:
            for key in ("id", "label", "description", "associatedNodeID"):
                assert isinstance(point[key], str)
            position = point["position"]
            assert len(position) == 3 and all(isinstance(x, float | int) for x in position)
            assert all(isinstance(point[k], bool) for k in ("selected", "locked", "visibility"))
            assert point["positionStatus"] in ("undefined", "preview", "defined")
        display = markup["display"]
        for key in ("color", "selectedColor"):
            assert len(display[key]) == 3 and all(0 <= c <= 1 for c in display[key])
        assert 0 <= display["opacity"] <= 1
        assert display["glyphType"] in ("Sphere3D", "Diamond3D", "Vertex2D", "Circle2D")
        for measurement in markup["measurements"]:
            assert isinstance(measurement["name"], str) and isinstance(measurement["units"], str)
            assert isinstance(measurement["value"], float | int)
            assert isinstance(measurement["enabled"], bool)
            assert isinstance(measurement.get("description", ""), str)


def test_slicer_markups(exported, fig8, channels):
    problem, _ = fig8
    folder = exported.out_dir / "slicer"
    for channel in channels:
        name = f"ch{channel.number:02d}-{channel.ribbon}.mrk.json"
        data = json.loads((folder / name).read_text())
        assert_markups_schema(data)
        (markup,) = data["markups"]
        assert markup["type"] == "Curve"
        assert markup["name"] == f"ch{channel.number:02d} ({channel.ribbon}[{channel.index}])"
        assert markup["coordinateSystem"] == "RAS" and markup["coordinateUnits"] == "mm"
        points = np.array([p["position"] for p in markup["controlPoints"]])
        assert points.shape[1] == 3 and len(points) >= channel.length / 2
        labels = [p["label"] for p in markup["controlPoints"]]
        assert labels[0] == f"ch{channel.number:02d} tip" and labels[-1].endswith(" entry")
        np.testing.assert_allclose(points[0], channel.tip, atol=1e-5)
        np.testing.assert_allclose(points[-1], channel.entry, atol=1e-5)
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        assert steps.max() <= 2.0 + 1e-6 and steps.sum() == pytest.approx(channel.length, 1e-3)
        # The curve's length measurement is the table's length, the one definition.
        (length,) = markup["measurements"]
        assert (length["name"], length["units"]) == ("length", "mm")
        assert (
            length["value"] == channel.length and "entry face to the tip" in length["description"]
        )
    data = json.loads((folder / "dwell_points.mrk.json").read_text())
    assert_markups_schema(data)
    (markup,) = data["markups"]
    assert markup["type"] == "Fiducial" and markup["coordinateSystem"] == "RAS"
    positions = np.array([p["position"] for p in markup["controlPoints"]])
    expected = np.vstack([dwell_points(spec) for spec in problem.ribbons])
    np.testing.assert_allclose(positions, expected, atol=1e-5)
    labels = [p["label"] for p in markup["controlPoints"]]
    assert len(set(labels)) == len(labels) and labels[:4] == [
        "ch01-1",
        "ch01-2",
        "ch01-3",
        "ch02-1",
    ]
    assert labels[-1] == "ch36-3"
    first = markup["controlPoints"][0]["description"]
    assert first == "ch01 (t2a[0]) dwell point 1, 2.50 mm from the tip"


def test_lumen_rings_on_the_entry_face_do_not_break_the_print(fig8, tmp_path):
    """Regression: a planner's ribbon t2b of implant-fig8 whose last lumen ring lay exactly in
    the entry face made the boolean cut zero-area slivers; the STL read back was not
    watertight. Rings on the entry plane are now slid off it."""
    problem, _ = fig8
    plan = read_plan(DATA / "implant-fig8-t2b.plan.json")
    report = export_plan(problem, plan, tmp_path / "t2b")
    assert report.channels == 6 and len(report.skipped) == 5
    printed = load(report, "implant_with_channels.stl")
    assert printed.is_watertight and printed.body_count == 1
    rings = off_the_plane(plan_channels(problem, plan, 1.0)[0].frames, problem.entry)
    assert np.abs(problem.entry.plane_offset(rings[:, :3, 3])).min() >= PLANE_GAP - 1e-12


@pytest.fixture(scope="module")
def twisted():
    """multi-ribbon with straight ribbons twisting on their way down (3 ribbons x 3 channels)."""
    problem = load_scenario("multi-ribbon")
    steps = [steps_to_entry(problem, spec, twist_rate=0.02) for spec in problem.ribbons]
    return problem, plan_of(problem, steps)


def test_lumens_merging_across_the_pitch_are_refused(twisted, tmp_path):
    # Merged neighbouring lumens once exported here (straight channels) but made the implant
    # "not watertight" on curved ones (implant-fig8, issue 28): no wall is no thin wall, so
    # --allow-thin-walls does not allow it.
    problem, plan = twisted
    wide = Printing(lumen=3.0)
    with pytest.raises(InputError, match=r"^lumen: 3 mm is too wide for the pitch 2.5 mm: "):
        export_plan(
            problem, plan, tmp_path / "wide", ExportOptions(printing=wide, allow_thin_walls=True)
        )
    assert not (tmp_path / "wide").exists()


def test_lumens_merging_across_ribbons_are_refused(tmp_path):
    # Two one-channel ribbons 1 mm thick, their faces 0.6 mm apart (clearance 0.5): a 2 mm
    # lumen bulges 0.5 mm out of each, and the two lumens overlap by 0.4 mm. The export once
    # wrote that print with --allow-thin-walls (one channel, two lumens).
    document = yaml.safe_load(resolve_scenario_path("multi-ribbon").read_text())
    document["channel"] = {"pitch": 3.0, "thickness": 1.0}
    first = document["ribbons"][0]
    document["ribbons"] = [
        first | {"name": name, "channels": 1, "start": first["start"] | {"position": [x, 0, 80]}}
        for name, x in (("r1", -0.8), ("r2", 0.8))
    ]
    problem = build_problem(parse_scenario(document), None)
    plan = plan_of(problem, [steps_to_entry(problem, spec) for spec in problem.ribbons])
    assert verify_plan(problem, plan).valid
    wide = ExportOptions(printing=Printing(catheter=1.6, lumen=2.0), allow_thin_walls=True)
    expected = r"^lumen: 2 mm leaves no wall between ch01 \(r1\[0\]\) and ch02 \(r2\[0\]\) \(-0\.4"
    with pytest.raises(InputError, match=expected):
        export_plan(problem, plan, tmp_path / "wide", wide)
    assert not (tmp_path / "wide").exists()
    narrow = ExportOptions(printing=Printing(catheter=1.0, lumen=1.1), allow_thin_walls=True)
    report = export_plan(problem, plan, tmp_path / "narrow", narrow)
    assert 0 < report.walls.between_lumens < 0.6


def test_twisted_channels_follow_the_binormal(twisted, tmp_path):
    problem, plan = twisted
    report = export_plan(problem, plan, tmp_path / "twist")
    assert report.channels == 9
    assert report.walls.between_lumens == pytest.approx(2.5 - 2 * corner_radius(LUMEN), abs=1e-3)
    # The outer channels of a twisting ribbon are helices: longer than the middle one.
    with report.path("channels.csv").open(newline="") as stream:
        lengths = [float(row["length_mm"]) for row in csv.DictReader(stream)][:3]
    assert lengths[0] == pytest.approx(lengths[2]) and lengths[0] > lengths[1] + 1e-3


def test_failed_export_leaves_the_folder_as_it_was(twisted, tmp_path, monkeypatch):
    problem, plan = twisted
    out = tmp_path / "out"
    export_plan(problem, plan, out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(export_module, "write_png", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        export_plan(problem, plan, out, ExportOptions(printing=Printing(catheter=1.5, lumen=1.5)))
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_export_replaces_the_slicer_folder(twisted, tmp_path):
    problem, plan = twisted
    out = tmp_path / "out"
    (out / "slicer").mkdir(parents=True)
    (out / "slicer" / "stale.mrk.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    export_plan(problem, plan, out)
    assert not (out / "slicer" / "stale.mrk.json").exists()
    assert len(list((out / "slicer").iterdir())) == 10
    assert (out / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("lumen", [0.0, -1.0, math.inf])
def test_unusable_lumen_is_refused_by_the_profile(lumen):
    with pytest.raises(ValueError, match=r"^lumen: "):
        profile_with(Printing(), lumen=lumen)


def test_lumen_wider_than_the_bends_is_an_input_error(twisted, tmp_path):
    problem, plan = twisted
    with pytest.raises(InputError, match=r"^lumen: "):
        export_plan(problem, plan, tmp_path / "out", ExportOptions(printing=Printing(lumen=25.0)))
    assert not (tmp_path / "out").exists()


def test_plan_of_another_scenario_is_an_input_error(twisted, fig8, tmp_path):
    _, plan = twisted
    problem, _ = fig8
    with pytest.raises(InputError, match=r"ribbons\[0\] \(r1\)"):
        export_plan(problem, plan, tmp_path / "out")


# --------------------------------------------------------------------------- command line


@pytest.fixture
def twisted_plan_file(twisted, tmp_path) -> Path:
    return write_plan(twisted[1], tmp_path / "plan.json")


def test_export_command(twisted_plan_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["export", "multi-ribbon", str(twisted_plan_file), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for fragment in ("implant_with_channels.stl", "view.html", "thinnest wall", "export time"):
        assert fragment in text
    assert trimesh.load_mesh(out / "implant_with_channels.stl").is_watertight


def test_export_command_with_unsolved_ribbon_exits_4(twisted, tmp_path, caplog):
    _, plan = twisted
    failed = replace(plan.ribbons[0], status=FAILED, reason="test")
    partial = replace(plan, ribbons=(failed, *plan.ribbons[1:]))
    path = write_plan(partial, tmp_path / "partial.json")
    out = tmp_path / "out"
    assert main(["export", "multi-ribbon", str(path), "--out", str(out)]) == 4
    assert len(list((out / "slicer").iterdir())) == 7  # r2 and r3, 3 channels each, + dwell
    assert "ribbon r1 is not solved" in caplog.text


def test_export_command_refuses_an_invalid_plan(twisted, tmp_path, capsys):
    _, plan = twisted
    # r2 moved 14 mm sideways, onto r1: it no longer starts at its start pose, and collides.
    poses = plan.ribbons[1].poses.copy()
    poses[:, 0, 3] -= 14.0
    broken = replace(plan, ribbons=(plan.ribbons[0], replace(plan.ribbons[1], poses=poses)))
    path = write_plan(broken, tmp_path / "broken.json")
    out = tmp_path / "out"
    assert main(["export", "multi-ribbon", str(path), "--out", str(out)]) == 3
    assert "nothing exported" in capsys.readouterr().out
    assert not out.exists()


def test_export_command_bad_lumen_is_one_line(twisted_plan_file, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["export", "multi-ribbon", str(twisted_plan_file), "--out", str(out), "--lumen", "0"]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lumen" in err[0] and err[0].startswith("ribbonplan export")
    assert not out.exists()
