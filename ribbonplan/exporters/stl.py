"""Solids for printing and inspection: lumens, the implant with its channels, ribbon solids.

A lumen is a closed tube swept along a channel's centre line (:mod:`.channels`): a regular
polygon of :data:`LUMEN_SIDES` sides in every cross-section plane (spanned by the ribbon's
normal and binormal), *circumscribing* the circle of the lumen diameter ``D``, so the printed
hole is at least ``D`` wide everywhere. All lumens are united with manifold3d and subtracted
from the implant; :mod:`.walls` measures the walls between them. Lengths are millimetres.
"""

from __future__ import annotations

import math
from pathlib import Path

import manifold3d
import numpy as np
import trimesh

from ribbonplan import checks
from ribbonplan.channels import Channel
from ribbonplan.errors import InputError
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.shapes import from_manifold, to_manifold
from ribbonplan.limits import MIN_LUMEN
from ribbonplan.problem import Problem

#: Sides of the lumen's cross-section polygon.
LUMEN_SIDES = 24

#: Least distance (mm) of a lumen ring's centre from the entry plane (see off_the_plane).
PLANE_GAP = 0.05


def corner_radius(diameter: float, sides: int = LUMEN_SIDES) -> float:
    """Corner radius (mm) of the regular polygon whose inscribed circle has ``diameter``."""
    return diameter / 2 / math.cos(math.pi / sides)


def off_the_plane(frames: np.ndarray, entry: EntryRegion) -> np.ndarray:
    """``frames`` (M, 4, 4) with every centre point within :data:`PLANE_GAP` mm of the entry
    plane slid along its tangent to :data:`PLANE_GAP` inside it.

    A ribbon's last pose lies exactly on the entry plane, so a lumen ring there would be
    coplanar with the implant's entry face, and the boolean would cut zero-area slivers that
    collapse when the STL is written in single precision. Sliding a sample along the tangent
    by a fraction of a millimetre keeps it on the centre line to within ``kappa * gap**2``.
    """
    frames = frames.copy()
    height = entry.plane_offset(frames[:, :3, 3])
    for i in np.flatnonzero(np.abs(height) < PLANE_GAP):
        tangent = frames[i, :3, 0]
        frames[i, :3, 3] -= (PLANE_GAP + height[i]) / (tangent @ entry.normal) * tangent
    return frames


def lumen_mesh(
    channel: Channel, diameter: float, entry: EntryRegion, sides: int = LUMEN_SIDES
) -> trimesh.Trimesh:
    """Closed tube (mm) of one channel: ``sides`` vertices per centre-line frame, capped ends.

    Vertex ``sides * i + j`` is corner ``j`` of frame ``i``; the caps are fans about the first
    and the last centre-line point (the last two vertices). Frames on the entry plane are
    moved off it first (:func:`off_the_plane`).
    """
    frames = off_the_plane(channel.frames, entry)
    angles = 2 * math.pi * np.arange(sides) / sides
    ring = corner_radius(diameter, sides) * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    normal, binormal = frames[:, :3, 1], frames[:, :3, 2]
    corners = (
        frames[:, None, :3, 3]
        + ring[None, :, 0, None] * normal[:, None]
        + ring[None, :, 1, None] * binormal[:, None]
    )  # (M, sides, 3)
    count = len(frames)
    j = np.arange(sides)
    a = sides * np.arange(count - 1)[:, None] + j  # (M-1, sides)
    b = a - j + (j + 1) % sides
    sides_faces = np.concatenate(
        [np.stack([a, b, b + sides], -1), np.stack([a, b + sides, a + sides], -1)]
    ).reshape(-1, 3)
    first, last = sides * count, sides * count + 1
    caps = np.concatenate(
        [
            np.stack([np.full(sides, first), (j + 1) % sides, j], -1),
            np.stack(
                [
                    np.full(sides, last),
                    sides * (count - 1) + j,
                    sides * (count - 1) + (j + 1) % sides,
                ],
                -1,
            ),
        ]
    )
    vertices = np.vstack([corners.reshape(-1, 3), frames[0, :3, 3], frames[-1, :3, 3]])
    mesh = trimesh.Trimesh(vertices, np.vstack([sides_faces, caps]), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def united_lumens(
    channels: list[Channel], diameter: float, entry: EntryRegion
) -> manifold3d.Manifold:
    """The union of every channel's lumen (lumens that touch or overlap merge)."""
    solids = [to_manifold(lumen_mesh(channel, diameter, entry)) for channel in channels]
    for channel, solid in zip(channels, solids, strict=True):
        if solid.status() != manifold3d.Error.NoError:
            raise RuntimeError(f"lumen of {channel.label} is not a manifold: {solid.status()}")
    if not solids:
        return manifold3d.Manifold()
    return manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)


def implant_with_channels(implant: trimesh.Trimesh, lumens: manifold3d.Manifold) -> trimesh.Trimesh:
    """The implant minus the lumens, a watertight mesh (mm).

    Raises:
        RuntimeError: if the boolean result is not watertight (a bug, not an input problem).
    """
    result = from_manifold(to_manifold(implant) - lumens)
    if not result.is_watertight:
        raise RuntimeError("the implant with its channels is not watertight")
    return result


def write_stl(mesh: trimesh.Trimesh, path: Path) -> None:
    """Write ``mesh`` as binary STL (single precision) and check that the file, read back, is
    still a watertight mesh.

    Raises:
        RuntimeError: if it is not (a bug, not an input problem).
    """
    mesh.export(path, file_type="stl")
    if not trimesh.load_mesh(path, file_type="stl").is_watertight:
        raise RuntimeError(f"{path.name} is not watertight once written")


def ribbon_solids(solids: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """The ribbons' closed tube meshes (mm) in one mesh (they are disjoint, so it stays
    watertight)."""
    return trimesh.util.concatenate(solids) if solids else trimesh.Trimesh()


def check_lumen(problem: Problem, lumen: float) -> None:
    """Raise InputError unless ``lumen`` is a diameter the channels can be swept with:
    finite, at least :data:`~ribbonplan.limits.MIN_LUMEN` and below the smallest bend
    diameter ``2 / max_curvature``. The error names the scenario's ``printing.lumen`` (and
    its file) when ``lumen`` is the scenario's, else the parameter ``lumen``.
    """
    field, file = lumen_field(problem, lumen)
    try:
        lumen = checks.at_least(lumen, MIN_LUMEN, field, "mm")
    except InputError as error:
        raise InputError(error.field, error.problem, file) from None
    bend = 1.0 / problem.limits.max_curvature
    if corner_radius(lumen) >= bend:
        raise InputError(
            field,
            f"{lumen:g} mm is too wide for channels bending at radius {bend:g} mm "
            "(the tube would fold into itself)",
            file,
        )


def check_lumen_pitch(problem: Problem, lumen: float) -> None:
    """Raise InputError (named as by :func:`check_lumen`) when a ribbon has neighbouring
    channels whose lumens, polygons of :data:`LUMEN_SIDES` sides (:func:`corner_radius`),
    would touch or overlap across the pitch: the implant minus such lumens is no closed
    solid, thin walls allowed or not."""
    pitch = problem.scenario.channel.pitch
    if any(spec.channels > 1 for spec in problem.ribbons) and 2 * corner_radius(lumen) >= pitch:
        field, file = lumen_field(problem, lumen)
        widest = math.floor(pitch * math.cos(math.pi / LUMEN_SIDES) * 1e4) / 1e4
        raise InputError(
            field,
            f"{lumen:g} mm is too wide for the pitch {pitch:g} mm: neighbouring channels' "
            f"lumens ({LUMEN_SIDES}-sided, {2 * corner_radius(lumen):.4g} mm corner to corner) "
            f"would touch or merge; the lumen must be under {widest:g} mm",
            file,
        )


def lumen_field(problem: Problem, lumen: float) -> tuple[str, str | None]:
    """The field an error about ``lumen`` names and its file: the scenario's
    ``printing.lumen`` when ``lumen`` is the scenario's, else the parameter ``lumen``."""
    if lumen == problem.scenario.printing.lumen:
        return "printing.lumen", None if problem.source is None else str(problem.source)
    return "lumen", None
