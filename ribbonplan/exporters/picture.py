"""The static picture of a plan (``view.png``, matplotlib's Agg canvas without pyplot): the
scene of :mod:`.view` from one viewpoint, with decimated meshes and the channel numbers at the
entry face. Lengths are mm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from matplotlib.colors import LightSource, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d import Axes3D
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from ribbonplan.plans import Plan
from ribbonplan.problem import Problem

from .view import (
    IMPLANT_COLOUR,
    OBSTACLE_COLOUR,
    TUMOUR_COLOUR,
    RibbonView,
    colour_rgb,
    decimated,
    plan_title,
    ribbon_views,
)

#: Most faces a scenario shape keeps in the picture (decimated with fast-simplification).
PNG_MAX_FACES = 1500
#: Font size (points) of the channel numbers in ``view.png``, and how far (mm) outside the
#: entry face they are written.
PNG_NUMBER_SIZE = 7.0
PNG_NUMBER_OFFSET = 2.0
#: Most ribbons named in a picture's legend; with more (a single-channel baseline's dozens of
#: one-channel ribbons) the legend would not fit in the axes and is left out.
PNG_LEGEND_MAX = 12


def _bounds(meshes) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (3,) of the bounding box of ``meshes`` (mm)."""
    corners = np.stack([mesh.bounds for mesh in meshes])
    return corners[:, 0].min(axis=0), corners[:, 1].max(axis=0)


def _faces(mesh: trimesh.Trimesh) -> np.ndarray:
    return np.asarray(mesh.vertices)[np.asarray(mesh.faces)]


def _frame(axes: Axes3D, low: np.ndarray, high: np.ndarray) -> None:
    """Axes from corner ``low`` to ``high`` (mm) at equal scale, labelled in mm, seen from the
    viewpoint of ``view.png``."""
    for setter, a, b in zip((axes.set_xlim, axes.set_ylim, axes.set_zlim), low, high, strict=True):
        setter(a, b)
    axes.set_box_aspect(high - low)
    axes.set_xlabel("x mm")
    axes.set_ylabel("y mm")
    axes.set_zlabel("z mm")
    axes.view_init(elev=15, azim=-60)


def draw_plan(
    axes: Axes3D,
    problem: Problem,
    plan: Plan,
    views: list[RibbonView] | None = None,
    title: str | None = None,
    numbers: bool = False,
) -> list[RibbonView]:
    """Draw the plan into the matplotlib 3D ``axes`` (``projection="3d"``); returns the
    :class:`RibbonView` list drawn.

    Draws the implant (translucent), obstacles, tumours and every solved ribbon's solid, all
    faces in one Poly3DCollection so that matplotlib sorts the translucent implant's faces and
    the ribbons' faces together by depth, then the dwell points on top (and, with
    ``numbers``, the channel numbers), a legend of the ribbons (of at most
    :data:`PNG_LEGEND_MAX`), axes in mm at equal scale and the viewpoint of ``view.png``.

    Args:
        axes: a 3D Axes (``figure.add_subplot(projection="3d")``).
        problem: the scenario.
        plan: the plan; its unsolved ribbons are left out.
        views: the plan's :func:`ribbon_views`, if already built.
        title: the axes' title; none when ``None``.
        numbers: also write each channel's number at its entry point (``view.png`` does).
    """
    views = ribbon_views(problem, plan) if views is None else views
    parts = [(decimated(problem.implant.mesh, PNG_MAX_FACES), IMPLANT_COLOUR, 0.12)]
    parts += [(decimated(s.mesh, PNG_MAX_FACES), OBSTACLE_COLOUR, 0.3) for s in problem.obstacles]
    parts += [(decimated(s.mesh, PNG_MAX_FACES), TUMOUR_COLOUR, 0.35) for s in problem.tumors]
    parts += [(view.solid, view.colour, 1.0) for view in views]
    polygons = np.concatenate([_faces(mesh) for mesh, _, _ in parts])
    colours = np.concatenate(
        [np.tile(to_rgba(colour, alpha), (len(mesh.faces), 1)) for mesh, colour, alpha in parts]
    )
    axes.add_collection3d(
        Poly3DCollection(
            polygons,
            facecolors=colours,
            linewidths=0.0,
            shade=True,
            lightsource=LightSource(azdeg=225, altdeg=45),
        )
    )
    axes.computed_zorder = False  # the dwell points, drawn last, stay visible
    for view in views:
        axes.scatter(*view.dwell_points.T, s=3, color="black", depthshade=False)
    if numbers:
        _draw_numbers(axes, problem, views)
    _frame(axes, *_bounds(mesh for mesh, _, _ in parts))
    handles = [Line2D([], [], color=v.colour, lw=6, label=v.name) for v in views]
    if 0 < len(handles) <= PNG_LEGEND_MAX:
        axes.legend(handles=handles, loc="upper left", fontsize=8)
    if title is not None:
        axes.set_title(title, fontsize=9)
    return views


def _draw_numbers(axes: Axes3D, problem: Problem, views: list[RibbonView]) -> None:
    """The numbers of each ribbon's first and last channel (index order: the rest lie between,
    one pitch apart), in the ribbon's colour darkened, :data:`PNG_NUMBER_OFFSET` mm outside
    their entry points; all of them would not be legible at this scale."""
    for view in views:
        colour = np.array(colour_rgb(view.colour)) * 0.6
        ends = view.channels[:1] + view.channels[1:][-1:]
        for channel in ends:
            where = channel.entry + PNG_NUMBER_OFFSET * problem.entry.normal
            axes.text(
                *where,
                str(channel.number),
                fontsize=PNG_NUMBER_SIZE,
                fontweight="bold",
                color=colour,
                ha="center",
                va="center",
                zorder=10,
            )


def write_png(
    problem: Problem,
    plan: Plan,
    path: Path,
    views: list[RibbonView] | None = None,
    dpi: int = 150,
) -> Path:
    """Write a static picture of the plan (matplotlib, Agg) to ``path``: :func:`draw_plan`
    with the channel numbers in one 3D Axes, titled with the plan's totals
    (:func:`plan_title`)."""
    figure = Figure(figsize=(8, 7))
    axes = figure.add_subplot(projection="3d")
    views = draw_plan(axes, problem, plan, views, numbers=True)
    figure.suptitle(plan_title(problem, plan, views).replace("; ", "\n"), fontsize=10)
    figure.savefig(path, dpi=dpi, format="png")
    return path
