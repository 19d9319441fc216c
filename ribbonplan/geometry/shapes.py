"""Scenario shapes as triangle meshes (trimesh) and as collision solids (coal).

Curved primitives are tessellated as inscribed meshes whose faces lie at most
:data:`~ribbonplan.tolerances.TESSELLATION_TOLERANCE` inside the true surface. Unions are
computed with manifold3d. Collision solids keep primitives exact (coal's box, cylinder and
sphere); only ``mesh`` shapes become BVH meshes. Lengths are millimetres.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import manifold3d
import numpy as np
import trimesh

from ribbonplan.errors import ScenarioError
from ribbonplan.geometry.solids import Solid, box_solid, cylinder_solid, mesh_solid, sphere_solid
from ribbonplan.limits import MAX_MAGNITUDE, MAX_MESH_BYTES, check_work
from ribbonplan.reading import checked_file
from ribbonplan.schema import Shape
from ribbonplan.tolerances import TESSELLATION_TOLERANCE

log = logging.getLogger("ribbonplan")


@dataclass(frozen=True)
class ShapeGeometry:
    """One scenario shape, ready for every use.

    Attributes:
        label: where it came from in the scenario, e.g. ``obstacles[1]``.
        mesh: closed triangle mesh (mm), inscribed in curved surfaces.
        solids: the convex primitives or BVH meshes whose union is the shape, for coal.
    """

    label: str
    mesh: trimesh.Trimesh
    solids: tuple[Solid, ...]


def build_shape(shape: Shape, label: str, base_dir: Path) -> ShapeGeometry:
    """Mesh and solids of a validated scenario shape; mesh paths are relative to ``base_dir``.

    Raises:
        ScenarioError: a mesh file is missing, unreadable or not watertight.
    """
    mesh, solids = _mesh_and_solids(shape, label, base_dir)
    return ShapeGeometry(label, mesh, tuple(solids))


def shape_mesh(shape: Shape, label: str, base_dir: Path) -> trimesh.Trimesh:
    """Closed triangle mesh (mm) of a scenario shape."""
    kind = shape.kind
    if kind == "box":
        return _box_mesh(shape.box.center, shape.box.size, shape.box.rotation)
    if kind == "cylinder":
        spec = shape.cylinder
        _check_triangles(4 * circle_segments(spec.radius), f"{label}.cylinder.radius")
        return cylinder_mesh(spec.center, spec.axis, spec.radius, spec.height)
    if kind == "sphere":
        _check_triangles(
            20 * 4 ** _sphere_subdivisions(shape.sphere.radius), f"{label}.sphere.radius"
        )
        return _sphere_mesh(shape.sphere.center, shape.sphere.radius)
    if kind == "mesh":
        return load_mesh(shape.mesh.path, f"{label}.mesh.path", base_dir)
    parts = [
        shape_mesh(part, f"{label}.union[{i}]", base_dir) for i, part in enumerate(shape.union)
    ]
    return union_meshes(parts)


def _mesh_and_solids(
    shape: Shape, label: str, base_dir: Path
) -> tuple[trimesh.Trimesh, list[Solid]]:
    """The shape's mesh and solids, every mesh file read once."""
    if shape.kind == "union":
        parts = [
            _mesh_and_solids(part, f"{label}.union[{i}]", base_dir)
            for i, part in enumerate(shape.union)
        ]
        return union_meshes([mesh for mesh, _ in parts]), [s for _, part in parts for s in part]
    mesh = shape_mesh(shape, label, base_dir)
    return mesh, [_primitive_solid(shape, mesh)]


def _primitive_solid(shape: Shape, mesh: trimesh.Trimesh) -> Solid:
    """The solid of a shape other than a union: coal's exact primitive, or the BVH of a mesh
    shape's ``mesh``."""
    kind = shape.kind
    if kind == "box":
        return box_solid(shape.box.center, shape.box.size, shape.box.rotation)
    if kind == "cylinder":
        spec = shape.cylinder
        return cylinder_solid(spec.center, spec.axis, spec.radius, spec.height)
    if kind == "sphere":
        return sphere_solid(shape.sphere.center, shape.sphere.radius)
    return mesh_solid(mesh)


def load_mesh(path: str, field: str, base_dir: Path) -> trimesh.Trimesh:
    """Read a closed mesh file (STL, OBJ, PLY), ``path`` relative to ``base_dir``, through the
    guarded read path (:func:`ribbonplan.reading.checked_file`, at most
    :data:`~ribbonplan.limits.MAX_MESH_BYTES`).

    The mesh must be one closed, consistently oriented surface with finite vertices within
    :data:`~ribbonplan.limits.MAX_MAGNITUDE` mm. An inside-out mesh (every normal pointing
    inwards, negative volume) is repaired, its orientation reversed, with one warning; every
    user of the scenario (planner, verifier, coverage, dose, export) sees the repaired mesh.

    Raises:
        ScenarioError: naming ``field`` when the file is missing, a folder, unreadable, too
            large, not a mesh, not watertight, not consistently oriented or of several shells.
    """
    full = base_dir / path
    shown = repr(str(full))
    try:
        checked_file(full, ScenarioError, MAX_MESH_BYTES)
    except ScenarioError as error:
        raise ScenarioError(field, f"mesh file {shown} {error.problem}") from None
    try:
        mesh = trimesh.load_mesh(full, process=True)
    except Exception as error:  # trimesh raises many kinds for corrupt files
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ScenarioError(field, f"cannot read mesh {shown}: {first}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ScenarioError(field, f"{shown} holds no triangle mesh")
    vertices = np.asarray(mesh.vertices)
    if not np.all(np.isfinite(vertices)) or np.abs(vertices).max() > MAX_MAGNITUDE:
        raise ScenarioError(
            field, f"mesh {shown} has a vertex that is not finite or beyond {MAX_MAGNITUDE:g} mm"
        )
    _check_closed_shell(mesh, field, shown)
    if mesh.volume < 0:
        mesh.invert()
        _warn_once(
            full,
            f"{field}: mesh {shown} is inside out (its normals point inwards); "
            "its orientation was reversed",
        )
    return mesh


def _check_closed_shell(mesh: trimesh.Trimesh, field: str, shown: str) -> None:
    """One closed, consistently oriented surface, else a ScenarioError naming ``field``."""
    if not mesh.is_watertight:
        raise ScenarioError(field, f"mesh {shown} is not watertight (closed)")
    if not mesh.is_winding_consistent:
        raise ScenarioError(
            field, f"mesh {shown} is not consistently oriented (some faces are flipped)"
        )
    bodies = mesh.body_count
    if bodies > 1:
        raise ScenarioError(
            field,
            f"mesh {shown} holds {bodies} separate closed surfaces (overlapping, nested or "
            "apart); a mesh shape must be one closed surface: give each part its own mesh "
            "shape (a union for an implant of several parts)",
        )


_warned: set[str] = set()


def _warn_once(path: Path, message: str) -> None:
    """Log ``message`` as a warning the first time it is said about ``path``."""
    key = f"{path.resolve()}:{message}"
    if key not in _warned:
        _warned.add(key)
        log.warning("%s", message)


def circle_segments(radius: float) -> int:
    """Number of polygon sides that keeps an inscribed polygon within tolerance of a circle."""
    ratio = max(-1.0, 1.0 - TESSELLATION_TOLERANCE / radius)
    return max(16, math.ceil(math.pi / math.acos(ratio)))


def _box_mesh(center, size, rotation) -> trimesh.Trimesh:
    transform = np.eye(4)
    if rotation is not None:
        transform[:3, :3] = np.asarray(rotation, dtype=float)
    transform[:3, 3] = center
    return trimesh.creation.box(extents=size, transform=transform)


def cylinder_mesh(center, axis, radius: float, height: float) -> trimesh.Trimesh:
    """Inscribed mesh of a solid cylinder (mm) with ``center`` the midpoint of its axis."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis)
    transform[:3, 3] = center
    return trimesh.creation.cylinder(
        radius=radius, height=height, sections=circle_segments(radius), transform=transform
    )


def _sphere_subdivisions(radius: float) -> int:
    """The icosphere subdivisions n that keep a sphere of ``radius`` (mm) within tolerance:
    its faces subtend about 1.107 / (2^n sqrt 3) rad, and their sagitta must stay in it."""
    max_angle = math.sqrt(2.0 * TESSELLATION_TOLERANCE / radius)
    return max(2, math.ceil(math.log2(1.107 / (math.sqrt(3.0) * max_angle))))


def _check_triangles(count: int, field: str) -> None:
    """The ``mesh_triangles`` work limit on a curved primitive's mesh of ``count``
    triangles, naming its radius ``field``."""
    check_work(
        "mesh_triangles",
        count,
        field,
        "triangles to mesh it within the tessellation tolerance",
        "a smaller radius",
    )


def _sphere_mesh(center, radius: float) -> trimesh.Trimesh:
    subdivisions = _sphere_subdivisions(radius)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    sphere.apply_translation(center)
    return sphere


def union_meshes(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Boolean union of closed meshes with manifold3d; a watertight trimesh."""
    total = to_manifold(meshes[0])
    for mesh in meshes[1:]:
        total = total + to_manifold(mesh)
    return from_manifold(total)


def to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    """Convert a closed trimesh to a manifold3d solid."""
    return manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )


def from_manifold(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    """Convert a manifold3d solid to a trimesh."""
    raw = solid.to_mesh()
    return trimesh.Trimesh(
        vertices=np.asarray(raw.vert_properties[:, :3], dtype=float),
        faces=np.asarray(raw.tri_verts, dtype=np.int64),
        process=True,
    )
