"""The interactive page of a plan for people (plotly), and what it shares with the static
image of :mod:`.picture` (the ribbons' views and colours).

The page (``view.html``) is self-contained: plotly's JavaScript is inlined, so it opens from
disk with no network. It shows the implant (translucent), the obstacles, the tumours, every
solved ribbon as a solid in its own colour, the dwell points, the entry region and, at the entry
face, each channel's number (as on the print and in ``channels.csv``). Hovering a ribbon shows
its name, its channels with their numbers and lengths, and its total curvature and torsion
(rad); hovering a dwell point names its ribbon, channel number and dwell index; hovering a
channel number shows that channel's length and dwell positions. Every length is
:attr:`~.channels.Channel.length` (entry face to tip along the centre line, the one definition
of :mod:`.channels`). The image (``view.png``, :mod:`.picture`) shows the same from one
viewpoint, with decimated meshes and the channel numbers at the entry face.

With a dose (:class:`IsodoseView`, from ``ribbonplan dose`` or ``view --dwells``), the page also
shows the isodose surfaces at :data:`ISODOSE_LEVELS` of the prescription (100 % and 150 %),
each a legend entry that a click hides or shows (plotly's isosurface, computed in the browser
from the dose grid).

Colours: ribbons take :data:`RIBBON_PALETTE` (shaded lighter and darker past its length); the
implant, obstacles and tumours take colours outside it (:data:`SCENE_COLOURS`). Lengths are mm.
"""

from __future__ import annotations

import json
import pkgutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import plotly.colors
import trimesh

from ribbonplan.channels import (
    LENGTH_DEFINITION,
    Channel,
    ribbon_channels,
    ribbon_sweep,
    solved_pairs,
)
from ribbonplan.dose.grid import DoseGrid, grid_points
from ribbonplan.errors import InputError
from ribbonplan.geometry.ribbon import dwell_points, tube_mesh
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem

#: The id of the plot's ``div`` in ``view.html``.
PLOT_ID = "ribbonplan-view"

#: A plotly trace or layout as plain data (what plotly.js reads), numpy arrays included.
PlotlyDict = dict[str, Any]

#: plotly's template of the page (its default, which ``go.Figure`` puts in every layout).
PAGE_TEMPLATE = "plotly"

#: Spacing (mm) of the cross-sections of the ribbon solids drawn.
VIEW_SPACING = 1.0

#: Most faces a scenario shape keeps in the page (decimated with fast-simplification).
HTML_MAX_FACES = 6000

IMPLANT_COLOUR = "#9aa5b1"
OBSTACLE_COLOUR = "#d62728"
TUMOUR_COLOUR = "#9467bd"

#: The colours of the scene's shapes; no ribbon colour is one of them.
SCENE_COLOURS = (IMPLANT_COLOUR, OBSTACLE_COLOUR, TUMOUR_COLOUR)

#: Isodose levels drawn, as fractions of the prescription, with their colours and opacities.
ISODOSE_LEVELS = (1.0, 1.5)
ISODOSE_STYLE = {1.0: ("#ffd700", 0.25), 1.5: ("#ff4500", 0.4)}
#: Grid spacing (mm) of the dose behind the isodose surfaces (the page holds every grid value
#: around the dose: 1 mm would hold 8 times as many as 2 mm).
ISODOSE_SPACING = 2.0

#: The ribbons' palette: plotly's D3 without its red, purple and grey (the obstacles', the
#: tumours' and one close to the implant's).
RIBBON_PALETTE = tuple(
    colour.lower()
    for colour in plotly.colors.qualitative.D3
    if colour.lower() not in (OBSTACLE_COLOUR, TUMOUR_COLOUR, "#7f7f7f")
)

#: Shades of the palette for ribbons past its length, round after round: mixed with white
#: (positive) or black (negative) by that fraction. Colours repeat past ``7 * 5`` ribbons.
SHADES = (0.0, -0.35, 0.35, -0.55, 0.55)


@dataclass(frozen=True)
class RibbonView:
    """What the pictures show of one solved ribbon.

    Attributes:
        name: the ribbon's name.
        channel_count: channels side by side.
        channels: its channels (numbers, lengths, entry points, dwell points), index order.
        total_curvature: sum of the steps' turn angles |k| (rad).
        total_torsion: sum of the steps' twist angles |w| (rad).
        colour: ``#rrggbb``.
        solid: closed mesh of the ribbon, dwell segment included (mm).
        dwell_points: (n, 3) its dwell points (mm), channel by channel, tip first (the
            channels' own, or the scenario's when ``channels`` is empty).
        unavailable: why ``channels`` is empty for a plan that cannot be exported (its last
            tangent does not leave through the entry face); empty otherwise.
    """

    name: str
    channel_count: int
    channels: tuple[Channel, ...]
    total_curvature: float
    total_torsion: float
    colour: str
    solid: trimesh.Trimesh
    dwell_points: np.ndarray
    unavailable: str = ""

    @property
    def summary(self) -> str:
        """One line: name, channels and totals."""
        return (
            f"{self.name}: {self.channel_count} channels, "
            f"total curvature {self.total_curvature:.3f} rad, "
            f"total torsion {self.total_torsion:.3f} rad"
        )

    @property
    def hover(self) -> str:
        """The ribbon's hover text: :attr:`summary`, then each channel's number, label and
        length (mm), then the definition of length (lines joined by ``<br>``)."""
        lines = [self.summary]
        lines += [f"{channel.title}: {channel.length:.1f} mm" for channel in self.channels]
        lines.append(f"length: {LENGTH_DEFINITION}" if self.channels else self.unavailable)
        return "<br>".join(lines)


def ribbon_colour(index: int) -> str:
    """The ``#rrggbb`` colour of the ribbon at ``index`` (0-based): :data:`RIBBON_PALETTE`,
    then its shades (:data:`SHADES`); never one of :data:`SCENE_COLOURS`."""
    base = RIBBON_PALETTE[index % len(RIBBON_PALETTE)]
    shade = SHADES[(index // len(RIBBON_PALETTE)) % len(SHADES)]
    rgb = np.array(colour_rgb(base))
    mixed = rgb + abs(shade) * ((1.0 if shade > 0 else 0.0) - rgb)
    return "#" + "".join(format(round(float(value) * 255), "02x") for value in mixed)


def ribbon_colours(names: list[str]) -> dict[str, str]:
    """A ``#rrggbb`` colour per ribbon name, in order (:func:`ribbon_colour`)."""
    return {name: ribbon_colour(i) for i, name in enumerate(names)}


def colour_rgb(colour: str) -> tuple[float, float, float]:
    """``#rrggbb`` as an (r, g, b) tuple in [0, 1]."""
    red, green, blue = (int(colour[i : i + 2], 16) / 255 for i in (1, 3, 5))
    return (red, green, blue)


def view_channels(problem: Problem, plan: Plan) -> dict[str, tuple[Channel, ...] | str]:
    """Every solved ribbon's channels, numbered 1..N as the exporters number them; for a ribbon
    whose channels cannot be made (an unverified plan whose last tangent does not leave
    through the entry face) the reason instead, and its numbers stay reserved."""
    found: dict[str, tuple[Channel, ...] | str] = {}
    number = 1
    for spec, ribbon in solved_pairs(problem, plan):
        try:
            channels = ribbon_channels(spec, ribbon, problem.entry, 0.0, first_number=number)
            found[spec.name] = tuple(channels)
        except InputError as error:
            found[spec.name] = f"channel lengths unavailable: {error.problem}"
        number += spec.channels
    return found


def ribbon_views(
    problem: Problem, plan: Plan, channels: list[Channel] | None = None
) -> list[RibbonView]:
    """The solved ribbons of ``plan``, each with its solid, channels, totals and colour.

    Args:
        problem: the scenario.
        plan: the plan; its unsolved ribbons are left out.
        channels: the exported channels (:func:`~.channels.plan_channels`), if already made;
            otherwise they are made here (:func:`view_channels`).
    """
    pairs = solved_pairs(problem, plan)
    if channels is None:
        by_ribbon = view_channels(problem, plan)
    else:
        by_ribbon = {s.name: tuple(c for c in channels if c.ribbon == s.name) for s, _ in pairs}
    colours = ribbon_colours([spec.name for spec in problem.ribbons])
    views = []
    for spec, ribbon in pairs:
        totals = ribbon.totals()
        poses = ribbon_sweep(spec, ribbon, VIEW_SPACING)
        found = by_ribbon[spec.name]
        views.append(
            RibbonView(
                name=spec.name,
                channel_count=spec.channels,
                channels=found if isinstance(found, tuple) else (),
                total_curvature=totals.total_curvature,
                total_torsion=totals.total_torsion,
                colour=colours[spec.name],
                solid=tube_mesh(poses, spec.width, spec.thickness),
                dwell_points=dwell_points(spec),
                unavailable=found if isinstance(found, str) else "",
            )
        )
    return views


def plan_title(problem: Problem, plan: Plan, views: list[RibbonView]) -> str:
    """Scenario, ribbons solved, channels with their range of lengths, and the plan's totals,
    in one line."""
    lengths = [channel.length for view in views for channel in view.channels]
    span = f" (lengths {min(lengths):.1f}-{max(lengths):.1f} mm)" if lengths else ""
    return (
        f"{problem.name}: {len(views)}/{len(plan.ribbons)} ribbons solved, "
        f"{sum(v.channel_count for v in views)} channels{span}; total curvature "
        f"{sum(v.total_curvature for v in views):.3f} rad, total torsion "
        f"{sum(v.total_torsion for v in views):.3f} rad"
    )


@dataclass(frozen=True)
class IsodoseView:
    """The dose the page shows as isodose surfaces.

    Attributes:
        grid: the dose (Gy) on a grid (:func:`ribbonplan.dose.grid.plan_dose_grid`).
        prescription: the prescribed dose (Gy); the surfaces lie at ``levels`` times it.
        levels: fractions of the prescription, each in :data:`ISODOSE_STYLE`.
    """

    grid: DoseGrid
    prescription: float
    levels: tuple[float, ...] = ISODOSE_LEVELS


def isodose_traces(isodose: IsodoseView) -> list[PlotlyDict]:
    """One plotly isosurface trace per level, on the part of the grid around the dose above the
    lowest level (two grid cells of margin, so that each surface closes inside it)."""
    dose, low = isodose.grid.dose, min(isodose.levels) * isodose.prescription
    hot = np.argwhere(dose >= low)
    if len(hot) == 0:
        return []
    start = np.maximum(hot.min(axis=0) - 2, 0)
    stop = np.minimum(hot.max(axis=0) + 3, dose.shape)
    box = tuple(slice(a, b) for a, b in zip(start, stop, strict=True))
    axes = [axis[cut] for axis, cut in zip(isodose.grid.axes, box, strict=True)]
    points = grid_points(axes).astype(np.float32)  # float32: half the page's size
    values = dose[box].transpose().ravel().astype(np.float32)  # x fastest, as the points
    traces = []
    for level in isodose.levels:
        level_dose = level * isodose.prescription
        colour, opacity = ISODOSE_STYLE[level]
        traces.append(
            {
                "type": "isosurface",
                **_xyz(points),
                "value": values,
                "isomin": level_dose,
                "isomax": level_dose,
                "surface": {"count": 1},
                "colorscale": [[0, colour], [1, colour]],
                "showscale": False,
                "opacity": opacity,
                "caps": {axis: {"show": False} for axis in "xyz"},
                "name": f"{level:.0%} isodose ({level_dose:g} Gy)",
                "showlegend": True,
                "hovertext": f"{level:.0%} of the prescription, {level_dose:g} Gy",
                "hoverinfo": "text",
            }
        )
    return traces


def decimated(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """``mesh`` with at most about ``max_faces`` faces (quadric decimation), for display."""
    if len(mesh.faces) <= max_faces:
        return mesh
    return mesh.simplify_quadric_decimation(face_count=max_faces)


def _xyz(points: np.ndarray) -> PlotlyDict:
    """A trace's ``x``, ``y`` and ``z``: the columns of ``points`` (n, 3) (mm)."""
    return dict(zip("xyz", np.asarray(points).T, strict=True))


def _mesh_trace(
    mesh: trimesh.Trimesh, name: str, colour: str, opacity: float, hover: str
) -> PlotlyDict:
    """A plotly mesh3d trace of ``mesh`` (mm) in one colour."""
    return {
        "type": "mesh3d",
        **_xyz(mesh.vertices),
        **dict(zip("ijk", np.asarray(mesh.faces).T, strict=True)),
        "name": name,
        "color": colour,
        "opacity": opacity,
        "hovertext": hover,
        "hoverinfo": "text",
        "showlegend": True,
        "flatshading": False,
    }


def _scene_traces(problem: Problem) -> list[PlotlyDict]:
    implant = problem.implant.mesh
    traces = [
        _mesh_trace(
            decimated(implant, HTML_MAX_FACES),
            "implant",
            IMPLANT_COLOUR,
            0.15,
            f"implant, {implant.volume / 1000:.2f} cm^3",
        )
    ]
    for kind, shapes, colour, opacity in (
        ("obstacle", problem.obstacles, OBSTACLE_COLOUR, 0.35),
        ("tumour", problem.tumors, TUMOUR_COLOUR, 0.45),
    ):
        for i, shape in enumerate(shapes):
            traces.append(
                _mesh_trace(
                    decimated(shape.mesh, HTML_MAX_FACES),
                    f"{kind} {i + 1}",
                    colour,
                    opacity,
                    f"{kind} {i + 1} ({shape.label}), {shape.mesh.volume / 1000:.2f} cm^3",
                )
            )
    outline = problem.entry.outline()
    outline = np.vstack([outline, outline[:1]])
    traces.append(
        {
            "type": "scatter3d",
            **_xyz(outline),
            "mode": "lines",
            "line": {"color": "black", "width": 4},
            "name": "entry",
            "hovertext": "entry region",
            "hoverinfo": "text",
        }
    )
    return traces


def _dwell_trace(view: RibbonView) -> PlotlyDict:
    """The ribbon's dwell points, each hover naming ribbon, channel number and dwell index."""
    points = view.dwell_points
    hover = [
        f"ribbon {view.name}, {channel.title}, dwell point {j + 1} "
        f"of {len(channel.dwell_points)}, {distance:.1f} mm from the tip"
        for channel in view.channels
        for j, distance in enumerate(channel.dwell_from_tip)
    ]
    if not view.channels:
        hover = [f"ribbon {view.name}, dwell point {i + 1}" for i in range(len(points))]
    return {
        "type": "scatter3d",
        **_xyz(points),
        "mode": "markers",
        "marker": {"size": 3, "color": view.colour, "line": {"color": "black", "width": 1}},
        "name": f"{view.name} dwell points",
        "legendgroup": view.name,
        "hovertext": hover,
        "hoverinfo": "text",
        "showlegend": False,
    }


def _channel_hover(channel: Channel) -> str:
    """A channel's hover: number, label, length and dwell positions (mm)."""
    distances = ", ".join(f"{d:.1f}" for d in channel.dwell_from_tip)
    return (
        f"{channel.title}<br>length {channel.length:.1f} mm: {LENGTH_DEFINITION}<br>"
        f"{len(channel.dwell_points)} dwell points at {distances} mm from the tip"
    )


def _number_trace(view: RibbonView) -> PlotlyDict:
    """Each channel's number at its entry point (text markers on the entry face)."""
    entries = np.array([channel.entry for channel in view.channels]).reshape(-1, 3)
    return {
        "type": "scatter3d",
        **_xyz(entries),
        "mode": "markers+text",
        "text": [str(channel.number) for channel in view.channels],
        "textposition": "middle center",
        "textfont": {"size": 11, "color": "black"},
        "marker": {"size": 2, "color": view.colour},
        "name": f"{view.name} channel numbers",
        "legendgroup": view.name,
        "hovertext": [_channel_hover(channel) for channel in view.channels],
        "hoverinfo": "text",
        "showlegend": False,
    }


def build_figure(
    problem: Problem,
    plan: Plan,
    views: list[RibbonView] | None = None,
    isodose: IsodoseView | None = None,
) -> PlotlyDict:
    """The plotly figure of a plan (see the module docstring) as plain data, ``data`` (the
    traces) and ``layout`` as ``go.Figure`` would write them: the scene, then for every
    solved ribbon its solid, its dwell points and its channel numbers (legend group: the
    ribbon's name), then the isodose surfaces of ``isodose`` if given."""
    views = ribbon_views(problem, plan) if views is None else views
    traces = _scene_traces(problem)
    for view in views:
        solid = _mesh_trace(view.solid, view.name, view.colour, 0.8, view.hover)
        solid["legendgroup"] = view.name
        traces += [solid, _dwell_trace(view), _number_trace(view)]
    if isodose is not None:
        traces += isodose_traces(isodose)
    layout = {
        "template": page_template(),
        "title": {"text": plan_title(problem, plan, views), "font": {"size": 14}},
        "scene": {
            "aspectmode": "data",
            **{f"{axis}axis": {"title": {"text": f"{axis} mm"}} for axis in "xyz"},
        },
        "margin": {"l": 0, "r": 0, "t": 40, "b": 0},
        "legend": {"itemsizing": "constant"},
    }
    return {"data": traces, "layout": layout}


def page_template() -> PlotlyDict:
    """The layout template :data:`PAGE_TEMPLATE` as plotly ships it (its JSON, read as
    plotly's own ``plotly.io.templates`` reads it, without building plotly's objects)."""
    path = f"package_data/templates/{PAGE_TEMPLATE}.json"
    return json.loads(pkgutil.get_data("plotly", path))


def write_html(
    problem: Problem,
    plan: Plan,
    path: Path,
    views: list[RibbonView] | None = None,
    isodose: IsodoseView | None = None,
) -> Path:
    """Write the self-contained interactive page (plotly's JavaScript inlined) to ``path``,
    with the isodose surfaces of ``isodose`` if given; the figure's arrays are written as
    plotly.js typed arrays (base64), as ``go.Figure`` writes them. The figure is not
    validated here (plotly's validation took longer than the rest of the page)."""
    import plotly.io
    from _plotly_utils.utils import convert_to_base64

    figure = build_figure(problem, plan, views, isodose)
    convert_to_base64(figure)
    plotly.io.write_html(
        figure,
        path,
        include_plotlyjs=True,
        full_html=True,
        div_id=PLOT_ID,
        config={"displaylogo": False, "responsive": True},
        validate=False,
    )
    return path
