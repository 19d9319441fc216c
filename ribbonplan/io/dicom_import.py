"""``ribbonplan import``: a clinic's CT and RT Structure Set as a scenario for ``ribbonplan
design`` (the implant, tumours, organs with their D2cc limits and obstacles as closed meshes,
the entry region, a design block, no ribbons).

Each ROI's contours (:mod:`.dicom_study`) give every CT voxel centre its in-plane signed
distance to them (inside by even-odd parity, so several contours and holes per slice are
kept); marching cubes (scikit-image) at level 0 turns that field into a closed surface
through the contours in each slice, capped halfway to the first slice without them; each
connected part is one closed mesh (STL), and an ROI of several parts a ``union``. The entry
region (``auto``) is the largest disk on the implant's largest flat face, its normal pointing
out. Lengths mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import yaml
from pydantic import TypeAdapter, ValidationError

from ribbonplan.errors import InputError
from ribbonplan.schema import Name

from .dicom_study import Contours, CTGrid, ct_grid, dicom_files, roi_contours, structure_set
from .files import file_stem, staged_directory
from .scenario import load_scenario

#: Flat faces: normals within this of the face's (radians) and points within this (mm) of
#: its plane.
FLAT_ANGLE, FLAT_OFFSET = math.radians(1.0), 0.05
#: What the entry disk keeps inside the flat face's edge (mm).
ENTRY_MARGIN = 0.5
#: What the imported scenario takes from design-fig8: channel, clearance, limits, design.
TEMPLATE = "design-fig8"


@dataclass(frozen=True)
class Request:
    """The ROIs to import: the implant's name, the tumours', the organs' with their D2cc
    limits (Gy or None) and the obstacles', and the entry (``auto`` or a disk)."""

    implant: str
    tumours: tuple[str, ...] = ()
    organs: tuple[tuple[str, float | None], ...] = ()
    obstacles: tuple[str, ...] = ()
    entry: str = "auto"


def roi_mask(contours: Contours, grid: CTGrid) -> np.ndarray:
    """(nx, ny, nz) bool: the CT voxels whose centres the ROI's contours enclose."""
    from skimage.draw import polygon as fill

    mask = np.zeros(grid.shape, dtype=bool)
    for k, polygons in contours.polygons.items():
        plane = np.zeros(grid.shape[:2], dtype=bool)
        for xy in polygons:
            index = grid.index_of(np.column_stack([xy, np.zeros(len(xy))]))
            i, j = fill(index[:, 0], index[:, 1], shape=grid.shape[:2])
            plane[i, j] ^= True  # even-odd: a contour inside another is a hole
        mask[:, :, k] = plane
    return mask


def roi_field(contours: Contours, grid: CTGrid) -> tuple[np.ndarray, float]:
    """(nx, ny, nz) float32: each CT voxel centre's in-plane signed distance (mm, > 0 inside)
    to the ROI's contours, clipped to +-c, and c, the grid's largest step (mm). Slices without
    contours are -c, so that the surface's level 0 caps the ROI halfway between slices, and
    lies on the contours in each slice."""
    from scipy.ndimage import binary_dilation, binary_erosion

    mask = roi_mask(contours, grid)
    clip = float(np.abs(grid.step).max())
    field = np.where(mask, clip, -clip).astype(np.float32)
    reach = math.ceil(clip / np.abs(grid.step[:2]).min()) + 1
    for k, polygons in contours.polygons.items():
        plane = mask[:, :, k]
        band = binary_dilation(plane, iterations=reach) & ~binary_erosion(plane, iterations=reach)
        i, j = np.nonzero(band)
        centres = grid.origin[:2] + np.column_stack([i, j]) * grid.step[:2]
        distance = _distance_to_polygons(centres, polygons)
        field[i, j, k] = np.clip(np.where(plane[i, j], distance, -distance), -clip, clip)
    return field, clip


def _distance_to_polygons(points: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """(n,) distance (mm) of points (n, 2) to the nearest edge of the closed polygons."""
    start = np.vstack(polygons)
    end = np.vstack([np.roll(p, -1, axis=0) for p in polygons])
    best = np.full(len(points), np.inf)
    for chunk in range(0, len(start), 256):  # (points, 256 edges) at a time
        a, d = start[chunk : chunk + 256], end[chunk : chunk + 256] - start[chunk : chunk + 256]
        t = np.einsum("pek,ek->pe", points[:, None] - a[None], d) / np.maximum(
            np.einsum("ek,ek->e", d, d), 1e-24
        )
        nearest = a[None] + np.clip(t, 0, 1)[..., None] * d[None]
        best = np.minimum(best, np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1))
    return best


def field_meshes(field: np.ndarray, clip: float, grid: CTGrid) -> list[trimesh.Trimesh]:
    """The closed, outward-oriented surfaces (mm, scenario coordinates) of the field's level 0
    (marching cubes on the field padded with one voxel of outside), one per connected part,
    largest first."""
    from skimage.measure import marching_cubes

    padded = np.pad(field, 1, constant_values=-clip)
    vertices, faces, _, _ = marching_cubes(padded, level=0.0, allow_degenerate=False)
    vertices = grid.origin + (vertices - 1.0) * grid.step
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    parts = []
    for part in mesh.split(only_watertight=False):
        if len(part.faces) < 4:
            continue
        if part.volume < 0:  # marching cubes' winding depends on the grid's handedness
            part = trimesh.Trimesh(part.vertices, part.faces[:, ::-1], process=False)
        parts.append(part)
    return sorted(parts, key=lambda part: -part.volume)


def flat_entry(implant: trimesh.Trimesh) -> dict[str, Any]:
    """The ``entry`` block of the largest disk on the implant's largest flat face, inset by
    :data:`ENTRY_MARGIN`, its normal the face's (outward).

    Raises:
        InputError: naming ``entry``, when the implant has no flat face.
    """
    normals, centres, areas = implant.face_normals, implant.triangles_center, implant.area_faces
    best = None
    for direction in np.unique(np.round(normals, 2), axis=0):
        direction = direction / max(np.linalg.norm(direction), 1e-12)
        aligned = np.flatnonzero(normals @ direction >= math.cos(FLAT_ANGLE))
        if len(aligned) == 0:
            continue
        offset = centres[aligned] @ direction
        plane = aligned[np.abs(offset - offset.max()) <= FLAT_OFFSET]  # the outermost plane
        area = float(areas[plane].sum())
        if best is None or area > best[0]:
            best = (area, direction, plane)
    if best is None or best[0] <= 0:
        raise InputError("entry", "the implant has no flat face: give the entry as a disk")
    _, normal, plane = best
    centre = (areas[plane][:, None] * centres[plane]).sum(axis=0) / areas[plane].sum()
    edges = trimesh.Trimesh(implant.vertices, implant.faces[plane], process=False).outline()
    rim = np.vstack([entity.discrete(edges.vertices) for entity in edges.entities])
    radius = float(np.linalg.norm(rim - centre, axis=1).min()) - ENTRY_MARGIN
    if radius <= 0:
        raise InputError("entry", "the implant's flat face is too small for an entry region")
    return {"disk": {"center": _floats(centre), "normal": _floats(normal), "radius": radius}}


def _floats(values: np.ndarray) -> list[float]:
    return [round(float(v), 9) + 0.0 for v in values]  # + 0.0: no -0.0


def disk_entry(text: str) -> dict[str, Any]:
    """The ``entry`` block of ``disk:CX,CY,CZ,NX,NY,NZ,R`` (mm)."""
    try:
        values = [float(v) for v in text.removeprefix("disk:").split(",")]
    except ValueError:
        values = []
    if not text.startswith("disk:") or len(values) != 7 or not all(map(math.isfinite, values)):
        raise InputError("entry", f"must be auto or disk:CX,CY,CZ,NX,NY,NZ,R, got {text!r}")
    return {"disk": {"center": values[:3], "normal": values[3:6], "radius": values[6]}}


def scenario_file_name(name: str) -> str:
    """The file :func:`import_study` writes the scenario ``name`` to: ``<name>.yaml``, the
    name as :func:`~ribbonplan.io.files.file_stem` makes it a file name (its meshes are
    ``<stem>-implant.stl``, ...)."""
    return f"{file_stem(name)}.yaml"


def import_study(folder: Path | str, out_dir: Path | str, request: Request, name: str) -> Path:
    """Read the DICOM folder, build every requested ROI's meshes and write the scenario
    ``name`` with them into ``out_dir`` (all or nothing, as :func:`scenario_file_name`); its
    path. The scenario is loaded back before it is moved in, so that it is a valid one.

    Raises:
        InputError: naming the file, ROI or option (see :mod:`.dicom_study`), or ``name``
            when it is empty or has an unprintable character.
    """
    check_name(name)
    files = dicom_files(Path(folder))
    path, rtstruct = structure_set(files)
    grid = ct_grid(files, _referenced_series(rtstruct))
    out_dir, stem = Path(out_dir), file_stem(name)
    with staged_directory(out_dir) as staging:
        shapes, implant = _shapes(path, rtstruct, grid, request, staging, stem)
        entry = flat_entry(implant) if request.entry == "auto" else disk_entry(request.entry)
        document = _document(name, shapes, entry, request)
        scenario = staging / scenario_file_name(name)
        scenario.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
        load_scenario(scenario)
    return out_dir / scenario_file_name(name)


def check_name(name: str) -> None:
    """:class:`InputError` naming ``name`` unless it is a scenario's name (FORMATS.md): at
    least one character, every one printable."""
    if not name:
        raise InputError("name", "must not be empty")
    try:
        TypeAdapter(Name).validate_python(name)
    except ValidationError as error:
        problem = error.errors()[0]["msg"].removeprefix("Value error, ")
        raise InputError("name", f"{problem}, got {name!r}") from None


def _referenced_series(rtstruct) -> str | None:
    """The CT series the structure set refers to, when it says."""
    try:
        frame = rtstruct.ReferencedFrameOfReferenceSequence[0]
        return str(
            frame.RTReferencedStudySequence[0].RTReferencedSeriesSequence[0].SeriesInstanceUID
        )
    except (AttributeError, IndexError, KeyError):
        return None


def _shapes(
    path, rtstruct, grid: CTGrid, request: Request, folder: Path, stem: str
) -> tuple[dict[str, Any], trimesh.Trimesh]:
    """The scenario's shapes of every requested ROI, their meshes written into ``folder``
    (``<stem>-implant.stl``, ...: another scenario's in the same folder are left alone), and
    the implant's mesh."""

    def shape(roi: str, option: str, label: str) -> tuple[dict[str, Any], list[trimesh.Trimesh]]:
        parts = field_meshes(
            *roi_field(roi_contours(path, rtstruct, grid, roi, option), grid), grid
        )
        if not parts:
            raise InputError(option, f"ROI {roi!r} encloses no CT voxel centre")
        files = []
        for k, part in enumerate(parts):
            file = f"{stem}-{label}{'' if len(parts) == 1 else f'-{k + 1}'}.stl"
            part.export(folder / file)
            files.append({"mesh": {"path": file}})
        return (files[0] if len(files) == 1 else {"union": files}), parts

    implant, parts = shape(request.implant, "implant", "implant")
    if len(parts) > 1:
        raise InputError(
            "implant", f"ROI {request.implant!r} has {len(parts)} separate parts, not one"
        )
    found: dict[str, Any] = {"implant": implant}
    found["tumors"] = [
        shape(n, "tumours", f"tumour-{i + 1}")[0] for i, n in enumerate(request.tumours)
    ]
    found["organs"] = [
        {"name": n, "shape": shape(n, "organs", _slug(n, i))[0]}
        | ({} if d is None else {"d2cc": d})
        for i, (n, d) in enumerate(request.organs)
    ]
    found["obstacles"] = [
        shape(n, "obstacles", f"obstacle-{i + 1}")[0] for i, n in enumerate(request.obstacles)
    ]
    return found, parts[0]


def _slug(name: str, index: int) -> str:
    """The file name of the ``index``-th organ, named ``name``."""
    keep = "".join(c if c.isalnum() or c in "-_" else "-" for c in name.strip().lower())
    return f"organ-{index + 1}-{keep.strip('-') or 'roi'}"


def _document(name: str, shapes: dict[str, Any], entry: dict, request: Request) -> dict[str, Any]:
    """The scenario: the shapes and entry, and design-fig8's channel, clearance, limits,
    weights and design block."""
    template = load_scenario(TEMPLATE).scenario.model_dump(mode="json", exclude_none=True)
    return {
        "format": "ribbonplan/scenario-1",
        "name": name,
        "units": "mm",
        "note": f"imported from DICOM by ribbonplan import (ROIs: {request.implant}"
        + "".join(f", {n}" for n in request.tumours + tuple(o for o, _ in request.organs))
        + ")",
        "implant": shapes["implant"],
        "entry": entry,
        "obstacles": shapes["obstacles"],
        "tumors": shapes["tumors"],
        "organs": shapes["organs"],
        **{key: template[key] for key in ("channel", "clearance", "limits", "weights", "design")},
    }
