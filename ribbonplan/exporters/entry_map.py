"""The entry-face map: a drawing to print and keep with the implant.

It shows the entry face as seen from outside the implant (looking along ``-normal``), in the
plane coordinates of :mod:`.labels`: ``u`` to the right, ``v`` up. On it: the face's outline,
every hole at its position (a circle of the lumen's diameter in its ribbon's colour) with the
channel's number where it is engraved (numbers that could not be engraved in red, beside their
hole), each ribbon's name beside its row, the engraved orientation mark with its ``u`` and ``v``
legs named, a scale bar in mm, a title and a legend (the axes in scenario coordinates, each
ribbon's channel numbers, the engraving's sizes).

The same drawing is written as SVG (plain XML, sized in mm: printed at 100 % it is at the scale
its title states) and as PNG (matplotlib, Agg). Drawing coordinates are paper millimetres,
``x`` right and ``y`` down; a face point ``(a, b)`` is drawn at
``(left + (a - a_min) * scale, top + (b_max - b) * scale)``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon

from ribbonplan.channels import Channel
from ribbonplan.geometry.entry import EntryRegion

from .labels import (
    CHARACTER_HEIGHT,
    ENGRAVING_DEPTH,
    STROKE,
    LabelLayout,
    layout_labels,
    plane_coordinates,
)
from .view import ribbon_colours

#: Paper mm per face mm, the largest of these that keeps the drawing :data:`MAX_WIDTH` wide.
SCALES = (4.0, 3.0, 2.0, 1.5, 1.0, 0.5)

#: Widest drawing (mm) before a smaller scale is taken: A4 portrait less 15 mm margins; the
#: drawing is at least :data:`MIN_WIDTH` wide, for its legend.
MAX_WIDTH, MIN_WIDTH = 180.0, 150.0

#: Face mm around the face's outline for the ribbons' names.
FACE_MARGIN = 7.0

#: Paper mm: the margin, the heights of the title block and of one legend line.
PAPER_MARGIN, TITLE_HEIGHT, LINE = 10.0, 26.0, 5.5

#: Heights (face mm) of the numbers and of the ribbons' names on the map.
NUMBER_SIZE, NAME_SIZE = 1.3, 1.6

SVG_NAMESPACE = "http://www.w3.org/2000/svg"
FONT = "DejaVu Sans, Arial, Helvetica, sans-serif"
OMITTED_COLOUR = "#d62728"
MARK_COLOUR = "#222222"
POINTS_PER_MM = 72.0 / 25.4
_ALIGN = {"start": "left", "middle": "center", "end": "right"}


@dataclass(frozen=True)
class Item:
    """One drawn element, in paper mm.

    Attributes:
        kind: ``"circle"``, ``"polygon"`` (closed), ``"line"`` (open polyline) or ``"text"``.
        points: (k, 2) vertices; the centre (circle) or the anchor (text) as (1, 2).
        radius: circle radius.
        text: the text; ``size`` its height (mm), ``anchor`` ``start``, ``middle`` or ``end``.
        stroke, fill: colours (``none`` for none); ``width``: stroke width (mm).
    """

    kind: str
    points: np.ndarray
    radius: float = 0.0
    text: str = ""
    size: float = 0.0
    anchor: str = "middle"
    stroke: str = "none"
    fill: str = "none"
    width: float = 0.25
    bold: bool = False


@dataclass
class _Canvas:
    """Face mm to paper mm (``scale``, offsets) and the items drawn so far."""

    scale: float
    left: float
    top: float
    a_min: float
    b_max: float
    items: list[Item] = field(default_factory=list)

    def at(self, ab: np.ndarray) -> np.ndarray:
        """Paper position(s) (..., 2) of face point(s) ``ab`` (..., 2)."""
        ab = np.asarray(ab, dtype=float)
        x = self.left + (ab[..., 0] - self.a_min) * self.scale
        y = self.top + (self.b_max - ab[..., 1]) * self.scale
        return np.stack([x, y], axis=-1)

    def text(self, where: np.ndarray | list[float], text: str, size: float, **style) -> None:
        """``text`` at paper point ``where`` (2,), ``size`` mm high."""
        self.items.append(Item("text", np.reshape(where, (1, 2)), text=text, size=size, **style))


def _choose_scale(width: float) -> float:
    """Largest of :data:`SCALES` that keeps a face ``width`` mm wide within the page."""
    for scale in SCALES:
        if width * scale + 2 * PAPER_MARGIN <= MAX_WIDTH:
            return scale
    return SCALES[-1]


def _vector(vector: np.ndarray) -> str:
    """``(x, y, z)`` with 3 significant digits (no ``-0``)."""
    return "(" + ", ".join(f"{x:.3g}" for x in np.asarray(vector) + 0.0) + ")"


def _draw_face(canvas: _Canvas, entry: EntryRegion) -> None:
    """The face's outline."""
    if entry.kind == "disk":
        centre = canvas.at(np.zeros(2))
        radius = entry.radius * canvas.scale
        canvas.items.append(
            Item(kind="circle", points=centre[None], radius=radius, stroke="black", width=0.5)
        )
    else:
        outline = canvas.at(plane_coordinates(entry, entry.outline()))
        canvas.items.append(Item("polygon", outline, stroke="black", width=0.5))


def _free_spot(
    candidates: np.ndarray, taken: list[tuple[np.ndarray, float]], need: float
) -> np.ndarray:
    """The first of ``candidates`` (k, 2) at least ``need`` (face mm) clear of every ``taken``
    disk (centre (2,), radius), else the clearest one."""
    centres = np.array([c for c, _ in taken]).reshape(-1, 2)
    radii = np.array([r for _, r in taken])
    distance = np.linalg.norm(candidates[:, None] - centres[None], axis=-1) - radii
    clearance = distance.min(axis=1, initial=np.inf)
    good = np.flatnonzero(clearance >= need)
    return candidates[good[0] if len(good) else int(np.argmax(clearance))]


def _obstacles(layout: LabelLayout) -> list[tuple[np.ndarray, float]]:
    """Disks (centre, radius; face mm) around the holes, the engraved numbers and the mark."""
    taken = [(hole, layout.lumen_radius) for hole in layout.holes]
    taken += [(label.center, 0.5 * CHARACTER_HEIGHT + 0.3) for label in layout.labels]
    if layout.mark is not None:
        taken += [(point, 0.5) for part in layout.mark.parts for point in part]
    return taken


def _draw_holes(
    canvas: _Canvas, channels: list[Channel], layout: LabelLayout, colours: dict[str, str]
) -> None:
    """Every hole and its number: at its engraved label, or in red at a free spot beside the
    hole when it is not engraved."""
    placed = {label.number: label for label in layout.labels}
    taken = _obstacles(layout)
    angles = np.radians(np.arange(0, 360, 30))
    around = np.stack([np.cos(angles), np.sin(angles)], axis=1) * (layout.lumen_radius + 1.3)
    for channel, hole in zip(channels, layout.holes, strict=True):
        radius = layout.lumen_radius * canvas.scale
        colour = colours[channel.ribbon]
        canvas.items.append(
            Item(
                kind="circle",
                points=canvas.at(hole)[None],
                radius=radius,
                stroke=colour,
                fill="white",
            )
        )
        label = placed.get(channel.number)
        if label is not None:
            where, ink = label.center, "black"
        else:
            where, ink = _free_spot(hole + around, taken, 1.0), OMITTED_COLOUR
            taken.append((where, 0.8))
        canvas.text(canvas.at(where), str(channel.number), NUMBER_SIZE * canvas.scale, fill=ink)
    _draw_names(canvas, channels, layout, colours, taken)


def _draw_names(
    canvas: _Canvas,
    channels: list[Channel],
    layout: LabelLayout,
    colours: dict[str, str],
    taken: list[tuple[np.ndarray, float]],
) -> None:
    """Each ribbon's name beside its row (across it, or beyond an end) where it is clearest."""
    ribbons = np.array([c.ribbon for c in channels])
    for name in dict.fromkeys(ribbons):
        holes = layout.holes[ribbons == name]
        row = holes.mean(axis=0)
        along = holes[-1] - holes[0]
        half = 0.5 * float(np.linalg.norm(along))
        along = along / half / 2 if half > 1e-9 else np.array([1.0, 0.0])
        across = np.array([-along[1], along[0]])
        reach = layout.lumen_radius + 0.6 * NAME_SIZE + 0.8
        steps = [
            across * reach,
            -across * reach,
            along * (half + reach + 1),
            -along * (half + reach + 1),
        ]
        where = _free_spot(row + np.array(steps), taken, 1.2)
        taken.append((where, 1.5))
        canvas.text(canvas.at(where), name, NAME_SIZE * canvas.scale, fill=colours[name], bold=True)


def _draw_mark(canvas: _Canvas, layout: LabelLayout) -> None:
    """The engraved orientation mark with its legs named ``u`` and ``v``."""
    if layout.mark is None:
        return
    for part in layout.mark.parts:
        canvas.items.append(Item("polygon", canvas.at(part), fill=MARK_COLOUR, width=0.0))
    tip = layout.mark.parts[1][1]
    leg = layout.mark.parts[2][2:].mean(axis=0)
    size = NAME_SIZE * canvas.scale
    canvas.text(canvas.at(tip + np.array([1.2, 0.0])), "u", size, fill=MARK_COLOUR, bold=True)
    canvas.text(canvas.at(leg + np.array([0.0, 1.3])), "v", size, fill=MARK_COLOUR, bold=True)


def _nice_length(width: float) -> float:
    """A round scale-bar length (mm) near a quarter of ``width``."""
    for length in (50.0, 20.0, 10.0, 5.0, 2.0, 1.0):
        if length <= width / 3:
            return length
    return 0.5


def _draw_scale_bar(canvas: _Canvas, where: np.ndarray, face_width: float) -> None:
    """A scale bar of face mm starting at paper point ``where`` (2,), ticks at its ends and
    middle."""
    length = _nice_length(face_width)
    end = where + np.array([length * canvas.scale, 0.0])
    canvas.items.append(Item("line", np.array([where, end]), stroke="black", width=0.6))
    for fraction in (0.0, 0.5, 1.0):
        x = where[0] + fraction * length * canvas.scale
        tick = np.array([[x, where[1] - 1.5], [x, where[1] + 1.5]])
        canvas.items.append(Item("line", tick, stroke="black", width=0.4))
        value = f"{fraction * length:g}" + (" mm" if fraction == 1.0 else "")
        canvas.text([x, where[1] - 3.2], value, 3.0, fill="black")


def _legend_lines(
    channels: list[Channel], entry: EntryRegion, layout: LabelLayout, colours: dict[str, str]
) -> list[tuple[str, str]]:
    """(text, colour) lines of the legend below the face."""
    lines = [
        (f"u = {_vector(entry.u)}, v = {_vector(entry.v)} (scenario coordinates, mm)", "black"),
        (f"outward normal n = {_vector(entry.normal)}, centre {_vector(entry.center)}", "black"),
    ]
    for name, colour in colours.items():
        numbers = [c.number for c in channels if c.ribbon == name]
        lines.append((f"ribbon {name}: channels {min(numbers)}-{max(numbers)}", colour))
    engraved = f"engraved: numbers {CHARACTER_HEIGHT:g} mm high, strokes {STROKE:g} mm wide, "
    lines.append((engraved + f"{ENGRAVING_DEPTH:g} mm deep", "black"))
    lines.append(("the dot after each engraved number marks its foot (bottom right)", "black"))
    if layout.mark is not None:
        mark = "orientation mark: the arrow points along +u, the short leg along +v"
        lines.append((mark, "black"))
    else:
        lines.append(("orientation mark: not engraved (no room on the face)", OMITTED_COLOUR))
    if layout.omitted:
        numbers = ", ".join(str(n) for n in layout.omitted)
        lines.append((f"not engraved (no room), in red: {numbers}", OMITTED_COLOUR))
    return lines


def map_items(
    channels: list[Channel],
    entry: EntryRegion,
    layout: LabelLayout,
    lumen: float,
    title: str,
) -> tuple[list[Item], float, float, float]:
    """The drawing: its items, width and height (paper mm) and scale (paper mm per mm)."""
    outline = plane_coordinates(entry, entry.outline())
    low, high = outline.min(axis=0) - FACE_MARGIN, outline.max(axis=0) + FACE_MARGIN
    face_width = float(high[0] - low[0])
    scale = _choose_scale(face_width)
    width = max(face_width * scale + 2 * PAPER_MARGIN, MIN_WIDTH)
    left = (width - face_width * scale) / 2
    canvas = _Canvas(scale, left, PAPER_MARGIN + TITLE_HEIGHT, low[0], high[1])
    canvas.text([width / 2, PAPER_MARGIN + 3], title, 6.0, fill="black", bold=True)
    lines = (
        "entry face seen from outside the implant (looking along -n): u right, v up",
        f"{len(channels)} channels, lumen {lumen:g} mm; scale {scale:g}:1 when printed at 100 %",
    )
    for i, line in enumerate(lines):
        canvas.text([width / 2, PAPER_MARGIN + 10 + 5 * i], line, 3.2, fill="black")
    colours = ribbon_colours(list(dict.fromkeys(c.ribbon for c in channels)))
    _draw_face(canvas, entry)
    _draw_holes(canvas, channels, layout, colours)
    _draw_mark(canvas, layout)
    bottom = canvas.top + float(high[1] - low[1]) * scale
    _draw_scale_bar(canvas, np.array([PAPER_MARGIN, bottom + 8.0]), face_width)
    y = bottom + 8.0 + 2 * LINE
    for text, colour in _legend_lines(channels, entry, layout, colours):
        canvas.text([PAPER_MARGIN, y], text, 3.0, fill=colour, anchor="start")
        y += LINE
    return canvas.items, width, y + PAPER_MARGIN - LINE, scale


def _svg_element(item: Item) -> ET.Element:
    """The SVG element of one item."""
    style = {"stroke": item.stroke, "fill": item.fill, "stroke-width": f"{item.width:.3f}"}
    if item.kind == "circle":
        (x, y), r = item.points[0], item.radius
        return ET.Element("circle", cx=f"{x:.3f}", cy=f"{y:.3f}", r=f"{r:.3f}", **style)
    if item.kind in ("polygon", "line"):
        points = " ".join(f"{x:.3f},{y:.3f}" for x, y in item.points)
        tag = "polygon" if item.kind == "polygon" else "polyline"
        return ET.Element(tag, points=points, **style)
    x, y = item.points[0]
    font = {
        "font-size": f"{item.size:.3f}",
        "font-family": FONT,
        "font-weight": "bold" if item.bold else "normal",
        "text-anchor": item.anchor,
        "dominant-baseline": "central",
    }
    element = ET.Element("text", x=f"{x:.3f}", y=f"{y:.3f}", fill=item.fill, **font)
    element.text = item.text
    return element


def write_svg(items: list[Item], width: float, height: float, path: Path) -> Path:
    """Write ``items`` as an SVG ``width`` x ``height`` mm (viewBox in mm) to ``path``."""
    size = {"width": f"{width:.2f}mm", "height": f"{height:.2f}mm"}
    view_box = f"0 0 {width:.2f} {height:.2f}"
    root = ET.Element("svg", xmlns=SVG_NAMESPACE, version="1.1", viewBox=view_box, **size)
    root.append(ET.Element("rect", width="100%", height="100%", fill="white"))
    root.extend(_svg_element(item) for item in items)
    ET.indent(root)
    Path(path).write_text(ET.tostring(root, encoding="unicode") + "\n", encoding="utf-8")
    return Path(path)


def write_map_png(
    items: list[Item], width: float, height: float, path: Path, dpi: int = 200
) -> Path:
    """Draw ``items`` with matplotlib (Agg) on a figure ``width`` x ``height`` mm, as PNG."""
    figure = Figure(figsize=(width / 25.4, height / 25.4), facecolor="white")
    axes = figure.add_axes((0, 0, 1, 1))
    axes.set_xlim(0, width)
    axes.set_ylim(height, 0)
    axes.set_axis_off()
    for item in items:
        linewidth = item.width * POINTS_PER_MM
        line = {"edgecolor": item.stroke, "facecolor": item.fill, "linewidth": linewidth}
        if item.kind == "circle":
            axes.add_patch(Circle(tuple(item.points[0]), item.radius, **line))
        elif item.kind == "polygon":
            axes.add_patch(Polygon(item.points, closed=True, **line))
        elif item.kind == "line":
            axes.add_line(Line2D(*item.points.T, color=item.stroke, linewidth=linewidth))
        else:
            axes.text(
                *item.points[0],
                item.text,
                color=item.fill,
                ha=_ALIGN[item.anchor],
                va="center",
                fontsize=item.size * POINTS_PER_MM,
                fontweight="bold" if item.bold else "normal",
                family="sans-serif",
            )
    figure.savefig(path, dpi=dpi, format="png", facecolor="white")
    return Path(path)


def write_entry_map(
    channels: list[Channel],
    entry: EntryRegion,
    svg_path: str | Path,
    png_path: str | Path,
    lumen: float,
    layout: LabelLayout | None = None,
    title: str = "Entry face",
) -> tuple[Path, Path]:
    """Write the entry-face map (see the module docstring) as SVG and PNG.

    Args:
        channels: the exported channels.
        entry: the entry region.
        svg_path, png_path: the files to write.
        lumen: the lumen diameter D (mm).
        layout: the engraved layout; :func:`.labels.layout_labels` of the above when None.
        title: the drawing's title, e.g. the scenario's name.

    Returns:
        The two paths.
    """
    if layout is None:
        layout = layout_labels(channels, entry, lumen)
    items, width, height, _ = map_items(channels, entry, layout, lumen, title)
    return write_svg(items, width, height, Path(svg_path)), write_map_png(
        items, width, height, Path(png_path)
    )
