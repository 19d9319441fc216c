"""Channel numbers and the orientation mark engraved into the entry face, and the entry map."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import manifold3d
import numpy as np
import pytest
import trimesh

from ribbonplan.channels import Channel, plan_channels
from ribbonplan.errors import InputError
from ribbonplan.exporters import labels
from ribbonplan.exporters.engraving import engrave_labels, engraving_section, engraving_solid
from ribbonplan.exporters.entry_map import OMITTED_COLOUR, SVG_NAMESPACE, write_entry_map
from ribbonplan.exporters.labels import (
    CHARACTER_HEIGHT,
    EDGE_MARGIN,
    ENGRAVING_DEPTH,
    HOLE_GAP,
    LABEL_GAP,
    glyph_strokes,
    layout_labels,
)
from ribbonplan.exporters.stl import corner_radius, implant_with_channels, united_lumens, write_stl
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.shapes import to_manifold
from ribbonplan.io.scenario import load_scenario
from ribbonplan.testing import implant_fig8_plan

LUMEN = 1.75
RADIUS = corner_radius(LUMEN)


@pytest.fixture(scope="module")
def fig8():
    """implant-fig8's hand-built plan: its channels, united lumens and printed implant."""
    problem = load_scenario("implant-fig8")
    channels = plan_channels(problem, implant_fig8_plan(problem), RADIUS)
    lumens = united_lumens(channels, LUMEN, problem.entry)
    printed = implant_with_channels(problem.implant.mesh, lumens)
    return problem, channels, lumens, printed


@pytest.fixture(scope="module")
def layout(fig8):
    problem, channels, _, _ = fig8
    return layout_labels(channels, problem.entry, LUMEN)


@pytest.fixture(scope="module")
def engraved(fig8, layout):
    problem, channels, _, printed = fig8
    return engrave_labels(printed, channels, problem.entry, LUMEN, layout=layout)


def boundary_samples(polygon: np.ndarray, spacing: float = 0.005) -> np.ndarray:
    """(n, 2) points every ``spacing`` mm along the closed ``polygon`` (k, 2)."""
    points = []
    for start, end in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        count = max(2, math.ceil(np.linalg.norm(end - start) / spacing))
        points.append(start + np.linspace(0, 1, count, endpoint=False)[:, None] * (end - start))
    return np.vstack(points)


def inside_convex(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(n,) whether each point lies inside the counter-clockwise convex ``polygon``."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    rel = points[:, None] - polygon[None]
    return (edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0] >= 0).all(axis=1)


def test_every_number_is_placed_and_the_mark_too(fig8, layout):
    _, channels, _, _ = fig8
    assert sorted(label.number for label in layout.labels) == list(range(1, len(channels) + 1))
    assert layout.omitted == () and layout.warnings == ()
    assert layout.mark is not None
    for label, channel in zip(layout.labels, channels, strict=True):
        assert (label.number, label.ribbon, label.index) == (
            channel.number,
            channel.ribbon,
            channel.index,
        )


def test_engraved_implant_is_one_watertight_solid(engraved, tmp_path):
    assert engraved.is_watertight and engraved.is_volume and engraved.is_winding_consistent
    assert engraved.body_count == 1
    write_stl(engraved, tmp_path / "engraved.stl")  # read back in single precision: watertight
    assert trimesh.load_mesh(tmp_path / "engraved.stl").is_watertight


def test_removed_volume_is_the_engraved_area_times_the_depth(fig8, layout, engraved):
    _, _, _, printed = fig8
    removed = printed.volume - engraved.volume
    assert removed == pytest.approx(engraving_section(layout).area() * ENGRAVING_DEPTH, rel=1e-4)
    # The area counted independently: the cells of a 0.02 mm lattice whose centres lie in a
    # stroke or a part of the mark, each cell once however many strokes overlap it.
    polygons = [stroke for label in layout.labels for stroke in label.strokes]
    cells: set[tuple[int, int]] = set()
    for polygon in [*polygons, *layout.mark.parts]:
        low, high = np.floor(polygon.min(axis=0) / 0.02), np.ceil(polygon.max(axis=0) / 0.02)
        index = np.stack(np.meshgrid(*[np.arange(low[k], high[k]) for k in range(2)]), -1)
        index = index.reshape(-1, 2)
        inside = inside_convex((index + 0.5) * 0.02, polygon)
        cells.update(map(tuple, index[inside].astype(int)))
    assert len(cells) * 0.02**2 * ENGRAVING_DEPTH == pytest.approx(removed, rel=0.02)
    assert 20 < removed < 120  # mm^3: 36 numbers and the mark, 0.5 mm deep


def test_no_label_comes_near_another_hole_or_label_or_the_edge(fig8, layout):
    problem, _, _, _ = fig8
    entry = problem.entry
    samples = [boundary_samples(label.box) for label in layout.labels]
    for i, (label, boundary) in enumerate(zip(layout.labels, samples, strict=True)):
        distance = np.linalg.norm(boundary[:, None] - layout.holes[None], axis=-1).min(axis=0)
        assert not inside_convex(layout.holes, label.box).any()
        own = distance[i]
        others = np.delete(distance, i)
        assert own >= RADIUS + HOLE_GAP - 0.01
        assert others.min() >= 2 * RADIUS - 0.01  # a lumen radius from every other hole's edge
        assert others.min() > own  # nearest to its own hole
        # Every stroke lies inside the box.
        up = np.array([-label.direction[1], label.direction[0]])
        local = (label.strokes.reshape(-1, 2) - label.center) @ np.stack([label.direction, up]).T
        half = np.abs((label.box - label.center) @ np.stack([label.direction, up]).T).max(axis=0)
        assert (np.abs(local) <= half + 1e-9).all()
        margin = entry.inside_margin(labels.plane_points(entry, boundary))
        assert margin.min() >= EDGE_MARGIN - 1e-6
        for j in range(i + 1, len(samples)):
            if np.linalg.norm(layout.labels[j].center - label.center) > 8.0:
                continue  # boxes are at most 4.2 mm across
            coarse = boundary[::4], samples[j][::4]  # every 0.02 mm
            gap = np.linalg.norm(coarse[0][:, None] - coarse[1][None], axis=-1).min()
            assert gap >= LABEL_GAP - 0.01
            assert not inside_convex(samples[j], label.box).any()


def test_engraving_cuts_no_lumen(fig8, layout):
    problem, _, lumens, _ = fig8
    cutter = engraving_solid(layout, problem.entry)
    assert cutter.volume() > 0
    assert (cutter ^ lumens).volume() == pytest.approx(0.0, abs=1e-9)


def test_numbers_read_unmirrored_with_their_foot_dot_at_the_bottom_right(layout):
    for label in layout.labels:
        direction, up = label.direction, np.array([-label.direction[1], label.direction[0]])
        angle = math.degrees(math.atan2(direction[1], direction[0]))
        assert -80 < angle <= 100  # left to right, or upwards when nearly vertical
        dot = label.strokes[-1].mean(axis=0) - label.center
        assert dot @ direction > 0 and dot @ up < 0
        assert len(label.strokes) == len(glyph_strokes(str(label.number)))
        # Digit height along ``up``.
        heights = label.strokes.reshape(-1, 2) @ up
        assert np.ptp(heights) == pytest.approx(CHARACTER_HEIGHT)


def test_the_mark_points_along_u_with_its_leg_along_v(layout):
    mark = layout.mark
    shaft, head, leg = (part - mark.corner for part in mark.parts)
    tip = head[np.argmax(head[:, 0])]
    assert tip[0] == pytest.approx(labels.MARK_LENGTH) and tip[1] == pytest.approx(0.0)
    assert leg[:, 1].max() == pytest.approx(labels.MARK_LEG)
    assert np.abs(leg[:, 0]).max() == pytest.approx(labels.MARK_STROKE / 2)
    assert shaft[:, 1].min() < 0 < shaft[:, 1].max()


def test_glyphs_are_digits_only():
    assert len(glyph_strokes("8")) == 8  # seven segments and the foot dot
    with pytest.raises(ValueError, match="only digits"):
        glyph_strokes("1a")


def test_engrave_accepts_a_manifold(fig8, layout, engraved):
    problem, channels, _, printed = fig8
    solid = to_manifold(printed)
    assert isinstance(solid, manifold3d.Manifold)
    again = engrave_labels(solid, channels, problem.entry, LUMEN, layout=layout)
    assert again.volume == pytest.approx(engraved.volume, rel=1e-9)


# --- a face too crowded for some numbers, and a channel leaving obliquely ---------------------

ENTRY = EntryRegion(
    kind="disk",
    center=np.zeros(3),
    normal=np.array([0.0, 0.0, 1.0]),
    u=np.array([1.0, 0.0, 0.0]),
    v=np.array([0.0, 1.0, 0.0]),
    radius=25.0,
    half_size=np.zeros(2),
    max_exit_angle=1.0,
)


def straight_channel(number, ribbon, index, ab, tilt: float = 0.0) -> Channel:
    """A straight channel through plane point ``ab`` (2,), its binormal (the row) along ``v``,
    tilted ``tilt`` rad from the normal towards ``+u``; from 8 mm deep to 2 mm past the face."""
    tangent = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    binormal = ENTRY.v
    normal = np.cross(binormal, tangent)
    entry = np.array([ab[0], ab[1], 0.0])
    frames = np.tile(np.eye(4), (3, 1, 1))
    for frame, depth in zip(frames, (-8.0, -4.0, 2.0), strict=True):
        frame[:3, :3] = np.column_stack([tangent, normal, binormal])
        frame[:3, 3] = entry + depth / math.cos(tilt) * tangent
    return Channel(number, ribbon, index, frames, entry, 8.0 / math.cos(tilt), np.zeros((0, 3)))


@pytest.fixture(scope="module")
def grid_channels():
    """Three ribbons of three channels, 2.5 mm apart both ways: the middle channel is boxed
    in, the ends of the middle row have room beyond them."""
    return [
        straight_channel(3 * r + k + 1, f"r{r}", k, ((r - 1) * 2.5, (k - 1) * 2.5))
        for r in range(3)
        for k in range(3)
    ]


def test_numbers_that_fit_nowhere_are_left_out_with_a_warning(grid_channels, caplog):
    layout = layout_labels(grid_channels, ENTRY, LUMEN)
    assert layout.omitted == (5,)  # the middle of the middle row
    assert sorted(label.number for label in layout.labels) == [1, 2, 3, 4, 6, 7, 8, 9]
    assert len(layout.warnings) == 1 and "channel 5 (r1[1])" in layout.warnings[0]
    assert "channel 5 (r1[1])" in caplog.text
    # The ends of the middle row are numbered beyond them, in line with the row (along v).
    ends = {label.number: label for label in layout.labels}
    beyond = np.array([0.0, RADIUS + HOLE_GAP + labels.text_size("4")[0] / 2])
    assert ends[4].center == pytest.approx(ends[4].hole - beyond)
    assert ends[6].center == pytest.approx(ends[6].hole + beyond)
    assert layout.mark is not None


def test_strict_layout_raises_naming_the_channel(grid_channels):
    with pytest.raises(InputError) as raised:
        layout_labels(grid_channels, ENTRY, LUMEN, strict=True)
    assert raised.value.field == "channel 5 (r1[1])"
    assert "no room" in raised.value.problem


def test_map_shows_unengraved_numbers_in_red(grid_channels, tmp_path):
    layout = layout_labels(grid_channels, ENTRY, LUMEN)
    svg, png = write_entry_map(grid_channels, ENTRY, tmp_path / "m.svg", tmp_path / "m.png", LUMEN)
    texts = ET.parse(svg).getroot().iter(f"{{{SVG_NAMESPACE}}}text")
    red = {t.text for t in texts if t.get("fill") == OMITTED_COLOUR}
    assert {text for text in red if text.isdigit()} == {"5"}
    assert "not engraved (no room), in red: 5" in red  # the legend says so
    assert png.stat().st_size > 1000 and layout.omitted == (5,)


def test_oblique_channel_keeps_its_numbers_off_the_lumen():
    tilt = math.radians(35.0)
    channels = [straight_channel(1, "a", 0, (0.0, 5.0), tilt=tilt)]
    layout = layout_labels(channels, ENTRY, LUMEN)
    expected = RADIUS / math.cos(tilt) + ENGRAVING_DEPTH * math.tan(tilt)
    assert layout.hole_radii[0] == pytest.approx(expected)
    implant = trimesh.creation.box(extents=(60.0, 60.0, 20.0))
    implant.apply_translation([0.0, 0.0, -10.0])
    lumens = united_lumens(channels, LUMEN, ENTRY)
    printed = implant_with_channels(implant, lumens)
    engraved = engrave_labels(printed, channels, ENTRY, LUMEN, layout=layout)
    assert engraved.is_watertight and engraved.body_count == 1
    assert (engraving_solid(layout, ENTRY) ^ lumens).volume() == pytest.approx(0.0, abs=1e-9)


def test_a_square_face_keeps_the_numbers_inside(grid_channels):
    square = replace(ENTRY, kind="rectangle", radius=0.0, half_size=np.array([6.0, 6.0]))
    layout = layout_labels(grid_channels[:3], square, LUMEN)
    assert [label.number for label in layout.labels] == [1, 2, 3]
    for label in layout.labels:
        assert square.inside_margin(labels.plane_points(square, label.box)).min() >= EDGE_MARGIN


# --- the entry map ------------------------------------------------------------------------------


def test_entry_map_svg_and_png(fig8, layout, tmp_path):
    problem, channels, _, _ = fig8
    svg, png = write_entry_map(
        channels, problem.entry, tmp_path / "map.svg", tmp_path / "map.png", LUMEN, layout, "fig8"
    )
    root = ET.parse(svg).getroot()
    assert root.tag == f"{{{SVG_NAMESPACE}}}svg" and root.get("width").endswith("mm")
    texts = [t.text for t in root.iter(f"{{{SVG_NAMESPACE}}}text")]
    assert {str(n) for n in range(1, 37)} <= set(texts)
    assert {channel.ribbon for channel in channels} <= set(texts)
    assert "fig8" in texts and "u" in texts and "v" in texts
    assert any(text.endswith(" mm") for text in texts)  # the scale bar
    circles = list(root.iter(f"{{{SVG_NAMESPACE}}}circle"))
    assert len(circles) == 1 + len(channels)  # the face and every hole
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
