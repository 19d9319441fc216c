"""The export bundle of a plan: STL solids for printing, 3D Slicer markups, a channel table, a
viewer.

:func:`export_plan` writes into a folder (see README, "Outputs"):

- ``implant_with_channels.stl``: the implant minus every channel's lumen, ready to print;
- ``channels.stl``: the lumens (tubes of diameter ``lumen`` from each channel's tip to
  :data:`~.channels.PAST_ENTRY` mm past the entry plane);
- ``ribbons.stl``: the ribbon solids (rectangular cross-section), for inspection;
- ``slicer/``: one 3D Slicer curve per channel and one point list of all dwell points;
- ``channels.csv``: one row per channel;
- ``view.html`` and ``view.png``: the interactive page and the static picture;
- ``entry_map.svg`` and ``entry_map.png``: the entry-face map (:mod:`.entry_map`).

The entry face of ``implant_with_channels.stl`` carries every channel's number and an
orientation mark, engraved (:mod:`.labels`).

The lumens follow the printing profile (the scenario's ``printing`` block, or one given): the
export measures the walls it made (:mod:`.walls`) and refuses, before writing anything, when
one is thinner than the profile's ``min_wall`` (:class:`ThinWallError`), unless told to allow
thin walls. Everything is written to a temporary folder beside the output folder and moved in
at the end, so a failed export leaves the folder as it was. Every STL file is read back and
checked to be watertight before it is moved in. Lengths are millimetres.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import manifold3d
import trimesh

from ribbonplan.channels import PAST_ENTRY, Channel, check_transfer_tube, plan_channels
from ribbonplan.errors import InputError, RibbonplanError
from ribbonplan.geometry.shapes import from_manifold
from ribbonplan.io.files import staged_directory
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.schema import Printing
from ribbonplan.status import SOLVED

from .engraving import engrave_labels
from .entry_map import write_entry_map
from .labels import LabelLayout, layout_labels
from .picture import write_png
from .slicer import write_markups
from .stl import (
    check_lumen,
    check_lumen_pitch,
    corner_radius,
    implant_with_channels,
    lumen_field,
    ribbon_solids,
    united_lumens,
    write_stl,
)
from .table import write_channel_table
from .view import RibbonView, colour_rgb, ribbon_views, write_html
from .walls import Wall, Walls, measure_walls

__all__ = [
    "CHANNELS_CSV",
    "CHANNELS_STL",
    "ENTRY_MAP_PNG",
    "ENTRY_MAP_SVG",
    "IMPLANT_STL",
    "PAST_ENTRY",
    "RIBBONS_STL",
    "SLICER_DIR",
    "VIEW_HTML",
    "VIEW_PNG",
    "ExportOptions",
    "ExportReport",
    "ThinWallError",
    "check_export",
    "export_plan",
    "write_html",
    "write_png",
]

#: Walls up to this many times the profile's ``min_wall`` are listed in the report, pair by pair.
WALL_REPORT_FACTOR = 2.0

IMPLANT_STL = "implant_with_channels.stl"
CHANNELS_STL = "channels.stl"
RIBBONS_STL = "ribbons.stl"
SLICER_DIR = "slicer"
CHANNELS_CSV = "channels.csv"
VIEW_HTML = "view.html"
VIEW_PNG = "view.png"
ENTRY_MAP_SVG = "entry_map.svg"
ENTRY_MAP_PNG = "entry_map.png"


class ThinWallError(RibbonplanError):
    """The export would print a wall thinner than the profile's ``min_wall``.

    Attributes:
        walls: every wall thinner than ``min_wall``, thinnest first.
        min_wall: the profile's least printable wall (mm).
    """

    def __init__(self, walls: tuple[Wall, ...], min_wall: float) -> None:
        self.walls, self.min_wall = walls, min_wall
        thinnest = walls[0]
        others = f" ({len(walls) - 1} more walls below it)" if len(walls) > 1 else ""
        super().__init__(
            f"the wall {thinnest.describe()} is {thinnest.thickness:.3f} mm, less than "
            f"min_wall {min_wall:g} mm{others}; nothing exported (allow_thin_walls exports "
            "anyway)"
        )


@dataclass(frozen=True, kw_only=True)
class ExportOptions:
    """How :func:`export_plan` prints the plan; every field has a default.

    Attributes:
        printing: the printing profile (catheter, lumen and least wall, mm); the scenario's if
            ``None`` (:func:`ribbonplan.printing.profile_with` overrides some values).
        allow_thin_walls: export even when a wall is thinner than the profile's ``min_wall``.
        transfer_tube: the afterloader's transfer tube up to the entry face (mm; 0: not
            given), added to the channels' inner and effective lengths in ``channels.csv``.
    """

    printing: Printing | None = None
    allow_thin_walls: bool = False
    transfer_tube: float = 0.0


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_plan` wrote and measured.

    Attributes:
        out_dir: the output folder.
        files: every file written (slicer files included), in the output folder.
        printing: the printing profile used (mm).
        transfer_tube: the transfer tube length in ``channels.csv`` (mm; 0: not given).
        channels: number of channels exported.
        skipped: names of the plan's ribbons that were not solved (not exported).
        implant_volume: volume of the implant (mm^3).
        lumen_volume: volume of the united lumens, the parts past the entry plane included
            (mm^3).
        removed_volume: implant volume minus the printed volume: the lumens inside (mm^3).
        printed_volume: volume of ``implant_with_channels.stl`` (mm^3), engraving included.
        engraved_volume: volume of the engraved numbers and orientation mark (mm^3).
        label_warnings: one sentence per channel number (or the mark) not engraved.
        walls: the thinnest walls (mm).
        seconds: wall-clock time of the export.
    """

    out_dir: Path
    files: tuple[Path, ...]
    printing: Printing
    transfer_tube: float
    channels: int
    skipped: tuple[str, ...]
    implant_volume: float
    lumen_volume: float
    removed_volume: float
    printed_volume: float
    engraved_volume: float
    label_warnings: tuple[str, ...]
    walls: Walls
    seconds: float

    @property
    def lumen(self) -> float:
        """The lumen diameter D (mm)."""
        return self.printing.lumen

    def path(self, name: str) -> Path:
        """The path of output ``name`` (e.g. ``"view.html"``) in the output folder."""
        return self.out_dir / name


def check_export(problem: Problem, printing: Printing, transfer_tube: float) -> float:
    """Raise InputError for a lumen the channels cannot be swept with (:func:`~.stl.check_lumen`)
    or that neighbouring channels' lumens would share (:func:`~.stl.check_lumen_pitch`), or a
    bad transfer tube length; the transfer tube length (mm) as a float."""
    check_lumen(problem, printing.lumen)
    check_lumen_pitch(problem, printing.lumen)
    return check_transfer_tube(transfer_tube)


def check_walls_exist(problem: Problem, walls: Walls, lumen: float) -> None:
    """Raise InputError (naming the lumen as :func:`~.stl.check_lumen_pitch` does) when two
    lumens of ``lumen`` mm touch or overlap, or one reaches the implant's outer surface: the
    print would join two channels or open one to the tissue, thin walls allowed or not."""
    broken = [wall for wall in walls.thin if wall.thickness <= 0]
    if not broken:
        return
    wall = broken[0]  # the thinnest
    what = "the lumens touch or overlap" if wall.second else "the lumen reaches the surface"
    others = f", and {len(broken) - 1} more walls" if len(broken) > 1 else ""
    field, file = lumen_field(problem, lumen)
    raise InputError(
        field,
        f"{lumen:g} mm leaves no wall {wall.describe()} ({wall.thickness:.3f} mm: {what}"
        f"{others}); no wall is no thin wall: a narrower lumen, or thicker ribbons or a "
        "larger clearance in the scenario",
        file,
    )


def export_plan(
    problem: Problem, plan: Plan, out_dir: str | Path, options: ExportOptions | None = None
) -> ExportReport:
    """Export the solved ribbons of ``plan`` into ``out_dir`` (see the module docstring), as
    ``options`` say (:class:`ExportOptions`: the printing profile, thin walls, the transfer
    tube in mm).

    The plan is not verified here (``ribbonplan export`` verifies it first). The profile's
    lumen is the diameter cut.

    Raises:
        InputError: the lumen diameter or the transfer tube length is unusable, two lumens
            touch or one reaches the outer surface (:func:`check_walls_exist`), the plan has
            no solved ribbon, or a plan ribbon does not match the scenario.
        ThinWallError: a wall is thinner than the profile's ``min_wall`` (nothing is written)
            and ``allow_thin_walls`` is False.
    """
    started = time.perf_counter()
    options = options or ExportOptions()
    printing = options.printing or problem.scenario.printing
    lumen = printing.lumen
    transfer_tube = check_export(problem, printing, options.transfer_tube)
    if not any(ribbon.status == SOLVED for ribbon in plan.ribbons):
        raise InputError("ribbons", "the plan has no solved ribbon to export")
    channels = plan_channels(problem, plan, corner_radius(lumen))
    walls = measure_walls(problem, channels, lumen, WALL_REPORT_FACTOR * printing.min_wall)
    check_walls_exist(problem, walls, lumen)
    thin = walls.below(printing.min_wall)
    if thin and not options.allow_thin_walls:
        raise ThinWallError(thin, printing.min_wall)
    solids = _Solids.build(problem, plan, channels, lumen)
    target = Path(out_dir)
    with staged_directory(target) as staging:
        files = _write_outputs(problem, plan, channels, solids, lumen, transfer_tube, staging)
    implant_volume = float(problem.implant.mesh.volume)
    printed, engraved = solids.printed.volume, solids.engraved.volume
    return ExportReport(
        out_dir=target,
        files=tuple(target / name for name in files),
        printing=printing,
        transfer_tube=transfer_tube,
        channels=len(channels),
        skipped=tuple(r.name for r in plan.ribbons if r.status != SOLVED),
        implant_volume=implant_volume,
        lumen_volume=float(solids.lumens.volume()),
        removed_volume=implant_volume - float(printed),
        printed_volume=float(engraved),
        engraved_volume=float(printed - engraved),
        label_warnings=solids.layout.warnings,
        walls=walls,
        seconds=time.perf_counter() - started,
    )


@dataclass(frozen=True)
class _Solids:
    """What an export builds before it writes: the viewer's ribbons, the united lumens, the
    implant with its channels before and after engraving, the label layout, the meshes."""

    views: list[RibbonView]
    lumens: manifold3d.Manifold
    printed: trimesh.Trimesh
    layout: LabelLayout
    engraved: trimesh.Trimesh
    lumen_mesh: trimesh.Trimesh
    ribbons: trimesh.Trimesh

    @classmethod
    def build(cls, problem: Problem, plan: Plan, channels: list[Channel], lumen: float) -> _Solids:
        """The solids of ``channels`` with lumens of diameter ``lumen`` (mm)."""
        views = ribbon_views(problem, plan, channels)
        lumens = united_lumens(channels, lumen, problem.entry)
        printed = implant_with_channels(problem.implant.mesh, lumens)
        layout = layout_labels(channels, problem.entry, lumen)  # logs each number left out
        engraved = engrave_labels(printed, channels, problem.entry, lumen, layout=layout)
        ribbons = ribbon_solids([view.solid for view in views])
        return cls(views, lumens, printed, layout, engraved, from_manifold(lumens), ribbons)


#: Every entry ``export`` writes into its folder (a trailing ``/``: a folder).
OUTPUT_NAMES = (
    IMPLANT_STL,
    CHANNELS_STL,
    RIBBONS_STL,
    CHANNELS_CSV,
    VIEW_HTML,
    VIEW_PNG,
    ENTRY_MAP_SVG,
    ENTRY_MAP_PNG,
    f"{SLICER_DIR}/",
)


def _write_outputs(
    problem: Problem,
    plan: Plan,
    channels: list[Channel],
    solids: _Solids,
    lumen: float,
    transfer_tube: float,
    staging: Path,
) -> list[str]:
    """Write every output into ``staging``; their paths relative to it."""
    for mesh, name in (
        (solids.engraved, IMPLANT_STL),
        (solids.lumen_mesh, CHANNELS_STL),
        (solids.ribbons, RIBBONS_STL),
    ):
        write_stl(mesh, staging / name)
    colours = {view.name: colour_rgb(view.colour) for view in solids.views}
    slicer = write_markups(channels, colours, staging / SLICER_DIR)
    write_channel_table(channels, staging / CHANNELS_CSV, transfer_tube)
    write_html(problem, plan, staging / VIEW_HTML, solids.views)
    write_png(problem, plan, staging / VIEW_PNG, solids.views)
    write_entry_map(
        channels,
        problem.entry,
        staging / ENTRY_MAP_SVG,
        staging / ENTRY_MAP_PNG,
        lumen,
        solids.layout,
        title=f"{problem.name}: entry face",
    )
    files = [name for name in OUTPUT_NAMES if not name.endswith("/")]
    return [*files, *(f"{SLICER_DIR}/{p.name}" for p in slicer)]
