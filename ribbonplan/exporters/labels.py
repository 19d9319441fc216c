"""Channel numbers and an orientation mark engraved into the implant's entry face.

Each channel's number (:attr:`.channels.Channel.number`) is engraved beside its hole, followed
by a dot at its foot (so ``12`` is not read upside down as ``21``, nor ``6`` as ``9``), and an
L-shaped mark (:class:`Mark`) shows the entry region's in-plane axes. Digits are seven-segment
glyphs of rectangular strokes (no font file); :mod:`.engraving` unites them in 2D (manifold3d
``CrossSection``), extrudes them once and subtracts them from the implant in one boolean.

**Plane coordinates** on the face are ``(a, b) = ((p - center) . u, (p - center) . v)`` (mm),
``u``, ``v`` the entry region's axes: as ``u x v = normal`` points out of the implant, ``a`` runs
right and ``b`` up for someone looking at the face from outside (along ``-normal``), so the
engraving reads unmirrored there; the entry map (:mod:`.entry_map`) uses the same axes.

**Placement** (:func:`layout_labels`, channels in number order): a number's box (the bounding
rectangle of its strokes) lies across the ribbon's row of holes (perpendicular to the ribbon's
binormal projected onto the plane), starting :data:`HOLE_GAP` from the hole's edge, first on
the side of the face's centre, then the other side, then a little farther out or shifted along
the row, then along the row beside the hole or beyond the row's end. The first candidate is
taken that keeps :data:`HOLE_GAP` from its hole, the larger of :data:`HOLE_GAP` and the lumen
radius from every other hole, lies :data:`OWNER_MARGIN` nearer its own hole than any other,
:data:`LABEL_GAP` from the labels placed before and :data:`EDGE_MARGIN` inside the face's edge.
A hole's footprint is a circle of radius ``R / cos(theta) + depth * tan(theta)`` (``R`` the
lumen polygon's corner radius, ``theta`` the exit angle): the lumen's section at every depth of
the engraving lies inside. Text reads left to right seen from outside, or upwards when its line
is within :data:`VERTICAL_TEXT` of vertical. A number that fits nowhere is left out with a
warning (:attr:`LabelLayout.warnings`, also logged; the entry map shows it in red), or raises
:class:`~ribbonplan.errors.InputError` with ``strict=True``. The mark goes as near the face's
centre as it fits (1 mm grid), :data:`MARK_CLEARANCE` from every hole and label.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ribbonplan.channels import Channel
from ribbonplan.errors import InputError
from ribbonplan.geometry.entry import EntryRegion

from .stl import corner_radius

log = logging.getLogger(__name__)

#: Height (mm) of a digit. With :data:`STROKE` wide strokes it leaves the two counters of a
#: seven-segment digit 0.4 mm tall, a land as wide as a stroke; 2 mm also fits across a row of
#: channels at 2.5 mm pitch with 0.5 mm between neighbouring numbers.
CHARACTER_HEIGHT = 2.0

#: Width (mm) of a digit (0.6 of its height, the usual seven-segment proportion): counters
#: 0.4 mm wide.
CHARACTER_WIDTH = 1.2

#: Width (mm) of every stroke, i.e. of the grooves: the width of a common FDM nozzle, the
#: narrowest groove an FDM slicer keeps open between perimeters, and 4 or more PolyJet voxels
#: (about 0.04-0.1 mm in-plane), so both printers reproduce it.
STROKE = 0.4

#: Space (mm) between two digits and before the foot dot: one stroke width.
CHARACTER_GAP = 0.4

#: Depth (mm) of the engraving below the entry face: 3-5 FDM layers (0.1-0.2 mm) or 15-30
#: PolyJet layers; as deep as a stroke is wide, so a groove stays visible after support
#: removal and light sanding (which take off 0.1 mm or so) and can hold wiped-in ink, yet
#: shallow enough (aspect 1.25) for the support to wash out of it.
ENGRAVING_DEPTH = 0.5

#: Least wall (mm) between a number's box and its own hole: 1.5 FDM extrusions, a sturdy rim.
HOLE_GAP = 0.6

#: Least space (mm) between two numbers' boxes (one stroke width).
LABEL_GAP = 0.4

#: Least distance (mm) of any engraving from the entry face's edge, which may be chamfered or
#: rounded in finishing and would chip where a groove breaks through it.
EDGE_MARGIN = 1.0

#: A number's box must lie at least this much (mm) nearer its own hole's centre than any other
#: hole's centre, so that no one pairs it with the wrong hole.
OWNER_MARGIN = 0.5

#: The orientation mark (mm): an arrow :data:`MARK_LENGTH` long along ``+u`` with a head
#: :data:`MARK_HEAD_LENGTH` long and :data:`MARK_HEAD_WIDTH` wide, and a plain leg
#: :data:`MARK_LEG` long along ``+v`` from the arrow's tail; strokes :data:`MARK_STROKE` wide.
MARK_LENGTH = 7.0
MARK_LEG = 3.5
MARK_STROKE = 0.6
MARK_HEAD_LENGTH = 1.8
MARK_HEAD_WIDTH = 2.0

#: Least distance (mm) of the orientation mark from any hole's edge or number's box.
MARK_CLEARANCE = 1.0

#: Lines of text within this angle (rad) of vertical read upwards, others left to right, so
#: that the numbers of a row across the face read the same way whichever way it leans.
VERTICAL_TEXT = math.radians(10.0)

#: Rounding allowance (mm) of the clearance checks.
_SLACK = 1e-9

#: Segments of the seven-segment digits: a top, b upper right, c lower right, d bottom,
#: e lower left, f upper left, g middle; the one is a centred bar (i) with a flag (j) at its
#: top left instead of the usual right-hand pair, so that ``11`` is not read as ``| |``.
SEGMENTS = {
    "0": "abcdef",
    "1": "ij",
    "2": "abdeg",
    "3": "abcdg",
    "4": "bcfg",
    "5": "acdfg",
    "6": "acdefg",
    "7": "abc",
    "8": "abcdefg",
    "9": "abcdfg",
}


@dataclass(frozen=True)
class Label:
    """One channel's engraved number.

    Attributes:
        number: the channel's number.
        ribbon: the channel's ribbon.
        index: the channel's index in its ribbon.
        hole: (2,) the hole's centre in plane coordinates (mm).
        center: (2,) the centre of the number's box (mm).
        direction: (2,) unit reading direction; the characters' up is it turned +90 deg.
        box: (4, 2) the box's corners, counter-clockwise (mm): the label's footprint.
        strokes: (k, 4, 2) the strokes' rectangles, counter-clockwise (mm).
    """

    number: int
    ribbon: str
    index: int
    hole: np.ndarray
    center: np.ndarray
    direction: np.ndarray
    box: np.ndarray
    strokes: np.ndarray

    @property
    def text(self) -> str:
        """The engraved digits (without the foot dot)."""
        return str(self.number)


@dataclass(frozen=True)
class Mark:
    """The orientation mark: an L whose long leg is an arrow along ``+u`` and whose short leg
    runs along ``+v`` from the arrow's tail (mirror images of it look different).

    Attributes:
        corner: (2,) the L's corner, the arrow's tail, in plane coordinates (mm).
        parts: convex polygons (k, 2), counter-clockwise (mm): shaft, head, leg.
    """

    corner: np.ndarray
    parts: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class LabelLayout:
    """Where everything goes on the entry face (plane coordinates, mm; module docstring).

    Attributes:
        labels: the placed numbers, in channel order.
        mark: the orientation mark, or None when it fits nowhere.
        holes: (N, 2) every channel's hole centre, in channel order.
        hole_radii: (N,) each hole's footprint radius on the face (mm).
        lumen_radius: the lumen polygon's corner radius (mm).
        omitted: numbers of the channels whose number could not be placed.
        warnings: one sentence per number or mark left out.
    """

    labels: tuple[Label, ...]
    mark: Mark | None
    holes: np.ndarray
    hole_radii: np.ndarray
    lumen_radius: float
    omitted: tuple[int, ...]
    warnings: tuple[str, ...]


def plane_coordinates(entry: EntryRegion, points: np.ndarray) -> np.ndarray:
    """(..., 2) plane coordinates (mm) of ``points`` (..., 3) projected onto the entry plane."""
    local = np.asarray(points, dtype=float) - entry.center
    return np.stack([local @ entry.u, local @ entry.v], axis=-1)


def plane_points(entry: EntryRegion, coordinates: np.ndarray, height: float = 0.0) -> np.ndarray:
    """(..., 3) points (mm) at plane coordinates (..., 2), ``height`` mm outside the plane."""
    ab = np.asarray(coordinates, dtype=float)
    return entry.center + ab[..., :1] * entry.u + ab[..., 1:2] * entry.v + height * entry.normal


def text_size(text: str) -> tuple[float, float]:
    """Width and height (mm) of ``text`` engraved with its foot dot."""
    return len(text) * (CHARACTER_WIDTH + CHARACTER_GAP) + STROKE, CHARACTER_HEIGHT


def _rectangle(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """(4, 2) counter-clockwise corners of an axis-aligned rectangle."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _segment(name: str, x: float) -> np.ndarray:
    """(4, 2) rectangle of segment ``name`` of the digit whose left edge is at ``x``."""
    w, h, s = CHARACTER_WIDTH, CHARACTER_HEIGHT, STROKE
    low, high = h / 2 - s / 2, h / 2 + s / 2
    boxes = {
        "a": (0, h - s, w, h),
        "b": (w - s, low, w, h),
        "c": (w - s, 0, w, high),
        "d": (0, 0, w, s),
        "e": (0, 0, s, high),
        "f": (0, low, s, h),
        "g": (0, low, w, high),
        "i": (w / 2 - s / 2, 0, w / 2 + s / 2, h),
        "j": (0, h - s, w / 2, h),
    }
    x0, y0, x1, y1 = boxes[name]
    return _rectangle(x + x0, y0, x + x1, y1)


def glyph_strokes(text: str) -> np.ndarray:
    """(k, 4, 2) stroke rectangles (mm) of ``text`` (digits) and its foot dot, in text
    coordinates: x along the line from the first digit's left edge, y up from the baseline.

    Raises:
        ValueError: if ``text`` holds anything but digits.
    """
    strokes = []
    for i, char in enumerate(text):
        if char not in SEGMENTS:
            raise ValueError(f"no glyph for {char!r}: only digits are engraved")
        left = i * (CHARACTER_WIDTH + CHARACTER_GAP)
        strokes += [_segment(name, left) for name in SEGMENTS[char]]
    dot = len(text) * (CHARACTER_WIDTH + CHARACTER_GAP)
    strokes.append(_rectangle(dot, 0.0, dot + STROKE, STROKE))
    return np.array(strokes)


def _turn(vector: np.ndarray) -> np.ndarray:
    """``vector`` (..., 2) turned +90 degrees (counter-clockwise seen from outside)."""
    return np.stack([-vector[..., 1], vector[..., 0]], axis=-1)


def upright(direction: np.ndarray) -> np.ndarray:
    """The reading direction (2,) along the line ``direction`` that reads left to right as seen
    from outside, or upwards (like a graph's vertical axis title) when the line lies within
    :data:`VERTICAL_TEXT` of vertical: its angle from ``+a`` is in (-90 deg + that, 90 deg +
    that]."""
    angle = math.atan2(direction[1], direction[0])
    low = -math.pi / 2 + VERTICAL_TEXT
    return direction if low < angle <= low + math.pi + 1e-12 else -direction


def text_transform(text: str, center: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(2, 3) affine map from the text coordinates of ``text`` (:func:`glyph_strokes`) to plane
    coordinates (mm): the text centred on ``center`` (2,), reading along the unit
    ``direction`` (2,). Columns: the text's x and y axes, then the origin."""
    width, height = text_size(text)
    up = _turn(direction)
    origin = center - direction * width / 2 - up * height / 2
    return np.column_stack([direction, up, origin])


def place_text(text: str, center: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, ...]:
    """The box (4, 2) and the strokes (k, 4, 2) of ``text`` centred on ``center`` (2,), reading
    along the unit ``direction`` (2,), in plane coordinates (mm)."""
    transform = text_transform(text, center, direction)
    box = _rectangle(0.0, 0.0, *text_size(text))
    return tuple(p @ transform[:, :2].T + transform[:, 2] for p in (box, glyph_strokes(text)))


# --- 2D geometry on convex polygons (counter-clockwise (k, 2) arrays) -------------------------


def point_polygon_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(n,) distance (mm) from each of ``points`` (n, 2) to the convex ``polygon`` (k, 2); 0 for
    points inside it."""
    points = np.atleast_2d(points)
    start, end = polygon, np.roll(polygon, -1, axis=0)
    edge = end - start  # (k, 2)
    rel = points[:, None, :] - start[None]  # (n, k, 2)
    t = np.clip((rel * edge).sum(-1) / (edge * edge).sum(-1), 0.0, 1.0)
    nearest = np.linalg.norm(rel - t[..., None] * edge, axis=-1).min(axis=1)
    inside = (edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0] >= 0).all(axis=1)
    return np.where(inside, 0.0, nearest)


def _separated(first: np.ndarray, second: np.ndarray) -> bool:
    """Whether an edge normal of either convex polygon separates the two (they do not
    overlap)."""
    for polygon in (first, second):
        edges = np.roll(polygon, -1, axis=0) - polygon
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward for CCW
        own = (polygon * normals).sum(1)
        other = (second if polygon is first else first) @ normals.T  # (m, k)
        if (other.min(axis=0) > own + 1e-12).any():
            return True
    return False


def polygon_distance(first: np.ndarray, second: np.ndarray) -> float:
    """Distance (mm) between two convex polygons (k, 2); 0 when they overlap."""
    if not _separated(first, second):
        return 0.0
    one_way = point_polygon_distance(first, second).min()
    return float(min(one_way, point_polygon_distance(second, first).min()))


# --- layout ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Holes:
    """Every hole on the face: centres (N, 2), footprint radii (N,), row directions (N, 2)."""

    centers: np.ndarray
    radii: np.ndarray
    rows: np.ndarray


def _holes(channels: list[Channel], entry: EntryRegion, lumen: float) -> _Holes:
    """The holes of ``channels`` on the face (see the module docstring)."""
    radius = corner_radius(lumen)
    centers = plane_coordinates(entry, np.array([c.entry for c in channels]).reshape(-1, 3))
    last = np.array([c.frames[-1, :3, :3] for c in channels]).reshape(-1, 3, 3)
    cosine = np.clip(last[:, :, 0] @ entry.normal, 1e-6, 1.0)
    tangent = np.sqrt(1.0 - cosine**2) / cosine
    radii = radius / cosine + ENGRAVING_DEPTH * tangent
    rows = plane_coordinates(entry, entry.center + last[:, :, 2])
    lengths = np.linalg.norm(rows, axis=1, keepdims=True)
    rows = np.where(lengths > 1e-9, rows / np.maximum(lengths, 1e-12), [1.0, 0.0])
    return _Holes(centers, radii, rows)


def _candidates(
    text: str, hole: np.ndarray, radius: float, row: np.ndarray, side: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(box centre (2,), long-axis direction (2,)) candidates for a number beside a hole,
    in order of preference (see the module docstring)."""
    width, height = text_size(text)
    near = radius + HOLE_GAP
    scored = []
    for other, s in enumerate((side, -side)):
        for offset in (0.0, 0.5, 1.0):
            for shift in (0.0, 0.5, -0.5, 1.0, -1.0):
                centre = hole + s * (near + offset + width / 2) + row * shift
                scored.append((offset + abs(shift) + 0.25 * other, centre, s))
        for shift in (0.0, width / 2, -width / 2):
            centre = hole + s * (near + height / 2) + row * shift
            scored.append((0.3 + abs(shift) + 0.25 * other, centre, row))
        # In line with the row, beyond its end (for the first and last channels).
        scored.append((0.6 + 0.25 * other, hole + (near + width / 2) * _turn(s), row))
    scored.sort(key=lambda item: item[0])
    return [(centre, axis) for _, centre, axis in scored]


def _gaps(
    polygon: np.ndarray, holes: _Holes, boxes: list[np.ndarray], entry: EntryRegion
) -> tuple[float, np.ndarray, np.ndarray, float]:
    """For a convex ``polygon`` (k, 2): its least margin inside the face's edge, its gaps to
    every hole's footprint (N,) and distances to their centres (N,), and its least gap to the
    ``boxes`` (mm; inf without any)."""
    edge = float(entry.inside_margin(plane_points(entry, polygon)).min())
    distance = point_polygon_distance(holes.centers, polygon)
    centre, reach = polygon.mean(axis=0), np.ptp(polygon, axis=0).sum()
    near = [box for box in boxes if np.linalg.norm(box.mean(axis=0) - centre) < reach + 5]
    box_gap = min((polygon_distance(polygon, box) for box in near), default=math.inf)
    return edge, distance - holes.radii, distance, box_gap


def _fits(
    box: np.ndarray,
    own: int,
    holes: _Holes,
    lumen_radius: float,
    placed: list[np.ndarray],
    entry: EntryRegion,
) -> bool:
    """Whether a number's ``box`` (4, 2) for hole ``own`` keeps every clearance."""
    edge, gap, distance, box_gap = _gaps(box, holes, placed, entry)
    others = np.arange(len(gap)) != own
    return bool(
        edge >= EDGE_MARGIN - _SLACK
        and box_gap >= LABEL_GAP - _SLACK
        and gap[own] >= HOLE_GAP - _SLACK
        and (gap[others] >= max(HOLE_GAP, lumen_radius) - _SLACK).all()
        and (distance[others] >= distance[own] + OWNER_MARGIN - _SLACK).all()
    )


def _place_number(
    channel: Channel,
    i: int,
    holes: _Holes,
    side: np.ndarray,
    lumen_radius: float,
    placed: list[np.ndarray],
    entry: EntryRegion,
) -> Label | None:
    """The first candidate label of channel ``i`` that fits, or None."""
    text = str(channel.number)
    for centre, axis in _candidates(text, holes.centers[i], holes.radii[i], holes.rows[i], side):
        direction = upright(axis)
        box, strokes = place_text(text, centre, direction)
        if _fits(box, i, holes, lumen_radius, placed, entry):
            hole = holes.centers[i]
            return Label(
                number=channel.number,
                ribbon=channel.ribbon,
                index=channel.index,
                hole=hole,
                center=centre,
                direction=direction,
                box=box,
                strokes=strokes,
            )
    return None


def _inward_sides(channels: list[Channel], holes: _Holes) -> np.ndarray:
    """(N, 2) for each hole the unit across-row direction on the side of the face's centre
    (taken for the ribbon's whole row, so that its numbers line up)."""
    sides = _turn(holes.rows)
    ribbons = np.array([c.ribbon for c in channels])
    for name in dict.fromkeys(ribbons):
        members = ribbons == name
        towards = -holes.centers[members].mean(axis=0)
        flip = (sides[members] @ towards).mean() < 0
        sides[members] *= -1.0 if flip else 1.0
    return sides


def mark_parts(corner: np.ndarray) -> tuple[np.ndarray, ...]:
    """The orientation mark's convex parts (k, 2) with the L's corner at ``corner`` (2,)."""
    w, head = MARK_STROKE / 2, MARK_LENGTH - MARK_HEAD_LENGTH
    shaft = _rectangle(-w, -w, head + 0.1, w)
    tip = np.array([[head, -MARK_HEAD_WIDTH / 2], [MARK_LENGTH, 0.0], [head, MARK_HEAD_WIDTH / 2]])
    leg = _rectangle(-w, -w, w, MARK_LEG)
    return tuple(corner + part for part in (shaft, tip, leg))


def _mark_fits(
    parts: tuple[np.ndarray, ...], holes: _Holes, boxes: list[np.ndarray], entry: EntryRegion
) -> bool:
    """Whether the mark's ``parts`` keep :data:`MARK_CLEARANCE` and :data:`EDGE_MARGIN`."""
    for part in parts:
        edge, gap, _, box_gap = _gaps(part, holes, boxes, entry)
        clearance = min(gap.min(initial=math.inf), box_gap)
        if edge < EDGE_MARGIN - _SLACK or clearance < MARK_CLEARANCE - _SLACK:
            return False
    return True


def _place_mark(holes: _Holes, boxes: list[np.ndarray], entry: EntryRegion) -> Mark | None:
    """The orientation mark nearest the face's centre that fits (1 mm grid), or None."""
    extent = entry.radius if entry.kind == "disk" else float(np.max(entry.half_size))
    steps = np.arange(-math.ceil(extent), math.ceil(extent) + 1, 1.0)
    grid = np.stack(np.meshgrid(steps, steps), axis=-1).reshape(-1, 2)
    middle = np.array([MARK_LENGTH, MARK_LEG]) / 2  # the L's bounding-box centre from its corner
    corners = grid - middle
    for corner in corners[np.argsort(np.linalg.norm(grid, axis=1), kind="stable")]:
        parts = mark_parts(corner)
        if _mark_fits(parts, holes, boxes, entry):
            return Mark(corner, parts)
    return None


def layout_labels(
    channels: list[Channel], entry: EntryRegion, lumen: float, strict: bool = False
) -> LabelLayout:
    """Place every channel's number and the orientation mark (see the module docstring).

    Args:
        channels: the exported channels.
        entry: the entry region.
        lumen: the lumen diameter D (mm).
        strict: raise instead of leaving out a number or the mark that does not fit.

    Raises:
        InputError: with ``strict``, naming the first channel (``channel 7 (t2b[0])``) whose
            number, or the ``orientation mark`` that, fits nowhere on the face.
    """
    lumen_radius = corner_radius(lumen)
    holes = _holes(channels, entry, lumen)
    sides = _inward_sides(channels, holes)
    labels: list[Label] = []
    omitted: list[int] = []
    warnings: list[str] = []
    for i, channel in enumerate(channels):
        label = _place_number(
            channel, i, holes, sides[i], lumen_radius, [x.box for x in labels], entry
        )
        if label is not None:
            labels.append(label)
            continue
        where = f"channel {channel.number} ({channel.label})"
        problem = "no room on the entry face to engrave its number beside its hole"
        if strict:
            raise InputError(where, problem)
        omitted.append(channel.number)
        warnings.append(f"{where}: {problem}; it is not engraved (see the entry map)")
    mark = _place_mark(holes, [label.box for label in labels], entry)
    if mark is None:
        problem = "no room on the entry face for the orientation mark"
        if strict:
            raise InputError("orientation mark", problem)
        warnings.append(f"orientation mark: {problem}; it is not engraved")
    for warning in warnings:
        log.warning("%s", warning)
    return LabelLayout(
        tuple(labels),
        mark,
        holes.centers,
        holes.radii,
        lumen_radius,
        tuple(omitted),
        tuple(warnings),
    )
