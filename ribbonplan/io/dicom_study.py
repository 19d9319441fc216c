"""Reading a clinic's CT series and RT Structure Set (``ribbonplan import``): the CT's grid and
the structure set's closed planar contours, checked, in the scenario's coordinates.

A DICOM folder holds one CT series (axial, evenly spaced, any slice order) and one RT
Structure Set whose frame of reference is the CT's and whose contours lie on its slices. Only
the CT's geometry is read (its pixels are not), so any transfer syntax will do. Patient
coordinates (LPS, mm) become scenario coordinates (RAS, mm) by ``(-x, -y, z)``, exactly as
:func:`ribbonplan.exporters.dicom.common.to_patient` maps them the other way. Each refusal is
an :class:`~ribbonplan.errors.InputError` naming the file or ROI.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pydicom
from pydicom.errors import InvalidDicomError
from pydicom.uid import UID

from ribbonplan.errors import InputError
from ribbonplan.limits import check_work

CT_STORAGE = "1.2.840.10008.5.1.4.1.1.2"
RT_STRUCTURE_SET_STORAGE = "1.2.840.10008.5.1.4.1.1.481.3"
#: Most files a DICOM folder may hold.
MAX_FILES = 20000
#: Relative tolerance on the slice spacing and the in-plane orientation.
GEOMETRY_TOLERANCE = 1e-3
#: Edge pairs a self-intersection test compares at once (memory: about 100 bytes each).
PAIRS_PER_BLOCK = 1 << 20


@dataclass(frozen=True)
class CTGrid:
    """The CT's voxel centres, in scenario coordinates.

    Attributes:
        origin: (3,) the centre (mm, RAS) of the voxel (0, 0, 0).
        step: (3,) the signed steps (mm, RAS) from voxel to voxel along the grid's axes
            (x, y, z of the scenario).
        shape: (nx, ny, nz) voxels.
        slices: (nz,) each slice's SOP Instance UID, in the grid's z order.
        frame_of_reference: the Frame of Reference UID.
    """

    origin: np.ndarray
    step: np.ndarray
    shape: tuple[int, int, int]
    slices: tuple[str, ...]
    frame_of_reference: str

    def index_of(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) fractional voxel indices of scenario points (n, 3) (mm)."""
        return (np.asarray(points, dtype=float) - self.origin) / self.step


@dataclass(frozen=True)
class Contours:
    """One ROI's contours: per slice (index into the CT's slices) its polygons (n, 2) in
    scenario x, y (mm)."""

    name: str
    number: int
    polygons: dict[int, list[np.ndarray]]


def dicom_files(folder: Path) -> list[tuple[Path, pydicom.Dataset]]:
    """Every file of ``folder`` (recursively) read as DICOM without its pixels."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(str(folder), "is not a folder of DICOM files")
    paths = sorted(p for p in folder.rglob("*") if p.is_file())
    if len(paths) > MAX_FILES:
        raise InputError(str(folder), f"holds {len(paths)} files, more than {MAX_FILES}")
    found = []
    for path in paths:
        try:
            dataset = pydicom.dcmread(path, stop_before_pixels=True)
        except (InvalidDicomError, OSError, ValueError, EOFError) as error:
            raise InputError(str(path), f"is not a DICOM file ({error})") from None
        syntax = dataset.file_meta.get("TransferSyntaxUID")
        if syntax is not None and not UID(syntax).is_transfer_syntax:
            raise InputError(str(path), f"has the transfer syntax {syntax}, unknown to pydicom")
        found.append((path, dataset))
    return found


def ct_grid(files: list[tuple[Path, pydicom.Dataset]], series: str | None = None) -> CTGrid:
    """The CT series' grid (the series ``series`` when given, else the only one)."""
    images = [(p, ds) for p, ds in files if ds.get("SOPClassUID") == CT_STORAGE]
    if series is not None:
        images = [(p, ds) for p, ds in images if ds.get("SeriesInstanceUID") == series]
    series_found = {ds.get("SeriesInstanceUID") for _, ds in images}
    if len(series_found) != 1:
        raise InputError("DICOM_DIR", f"needs one CT series, found {len(series_found)}")
    for path, ds in images:
        orientation = np.asarray(ds.get("ImageOrientationPatient", []), dtype=float)
        if orientation.shape != (6,) or not np.allclose(
            np.abs(orientation), [1, 0, 0, 0, 1, 0], atol=GEOMETRY_TOLERANCE
        ):
            raise InputError(
                str(path), f"is not an axial image (orientation {orientation.tolist()})"
            )
    return _grid(images)


def _grid(images: list[tuple[Path, pydicom.Dataset]]) -> CTGrid:
    first = images[0][1]
    orientation = np.asarray(first.ImageOrientationPatient, dtype=float)
    row, column = np.sign(orientation[:3]) * [1, 0, 0], np.sign(orientation[3:]) * [0, 1, 0]
    position = {p: np.asarray(ds.ImagePositionPatient, dtype=float) for p, ds in images}
    ordered = sorted(images, key=lambda item: position[item[0]][2])
    heights = np.array([position[p][2] for p, _ in ordered])
    gaps = np.diff(heights)
    if len(gaps) and (gaps.min() <= 0 or np.ptp(gaps) > GEOMETRY_TOLERANCE * gaps.mean()):
        raise InputError(
            str(ordered[0][0].parent),
            f"the CT's slices are not evenly spaced (gaps {gaps.min():.4g} to {gaps.max():.4g} mm)",
        )
    spacing = [float(v) for v in first.PixelSpacing]  # (row spacing, column spacing)
    check_work(
        "grid_points",
        float(first.Columns) * float(first.Rows) * len(ordered),
        "DICOM_DIR",
        "CT voxels",
        "a coarser CT",
    )
    corner = position[ordered[0][0]]
    step_lps = row * spacing[1] + column * spacing[0]
    flip = np.array([-1.0, -1.0, 1.0])  # LPS <-> RAS
    dz = float(gaps.mean()) if len(gaps) else float(first.get("SliceThickness", 1.0) or 1.0)
    return CTGrid(
        origin=corner * flip,
        step=np.array([step_lps[0], step_lps[1], dz]) * flip,
        shape=(int(first.Columns), int(first.Rows), len(ordered)),
        slices=tuple(ds.SOPInstanceUID for _, ds in ordered),
        frame_of_reference=str(first.FrameOfReferenceUID),
    )


def structure_set(files: list[tuple[Path, pydicom.Dataset]]) -> tuple[Path, pydicom.Dataset]:
    """The folder's one RT Structure Set."""
    found = [(p, ds) for p, ds in files if ds.get("SOPClassUID") == RT_STRUCTURE_SET_STORAGE]
    if len(found) != 1:
        raise InputError("DICOM_DIR", f"needs one RT Structure Set, found {len(found)}")
    return found[0]


def roi_names(rtstruct: pydicom.Dataset) -> dict[str, int]:
    """ROI name -> ROI number."""
    return {str(r.ROIName): int(r.ROINumber) for r in rtstruct.StructureSetROISequence}


def roi_contours(
    path: Path, rtstruct: pydicom.Dataset, grid: CTGrid, name: str, option: str
) -> Contours:
    """The contours of the ROI ``name`` on ``grid``'s slices (``option`` names where the ROI
    was asked for)."""
    names = roi_names(rtstruct)
    if name not in names:
        raise InputError(
            option, f"no ROI {name!r} in {path.name}; its ROIs: {', '.join(sorted(names))}"
        )
    frames = {str(r.ReferencedFrameOfReferenceUID) for r in rtstruct.StructureSetROISequence}
    if grid.frame_of_reference not in frames:
        raise InputError(
            str(path), "is a structure set of another frame of reference than the CT's"
        )
    number = names[name]
    item = next(
        (c for c in rtstruct.get("ROIContourSequence", []) if int(c.ReferencedROINumber) == number),
        None,
    )
    polygons: dict[int, list[np.ndarray]] = {}
    for k, contour in enumerate([] if item is None else item.get("ContourSequence", [])):
        where = f"{path.name}: ROI {name!r} contour {k + 1}"
        slice_index, polygon = _polygon(contour, grid, where)
        if len(polygon) >= 3:  # fewer points (a contoured pixel or two) enclose no area
            polygons.setdefault(slice_index, []).append(polygon)
    if not polygons:
        raise InputError(option, f"ROI {name!r} has no contours")
    return Contours(name, number, polygons)


def _polygon(contour: pydicom.Dataset, grid: CTGrid, where: str) -> tuple[int, np.ndarray]:
    """(slice index, (n, 2) scenario x, y) of one CLOSED_PLANAR contour on a CT slice."""
    kind = contour.get("ContourGeometricType")
    if kind != "CLOSED_PLANAR":
        raise InputError(where, f"is {kind}, not a CLOSED_PLANAR contour")
    points = np.asarray(contour.ContourData, dtype=float).reshape(-1, 3) * [-1.0, -1.0, 1.0]
    if np.ptp(points[:, 2]) > 1e-3:
        raise InputError(where, "is not planar: its points lie on several z")
    k = (points[0, 2] - grid.origin[2]) / grid.step[2]
    if abs(k - round(k)) > 1e-2 or not 0 <= round(k) < grid.shape[2]:
        raise InputError(where, f"lies at z {points[0, 2]:.4g} mm, on no CT slice")
    if self_intersects(points[:, :2]):
        raise InputError(where, "intersects itself")
    return round(k), points[:, :2]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The z component of u x v over (..., 2) arrays."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def self_intersects(polygon: np.ndarray) -> bool:
    """Whether two non-adjacent edges of the closed polygon (n, 2) cross; the edge pairs
    are compared :data:`PAIRS_PER_BLOCK` at a time, so memory stays bounded."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    n, d = len(a), b - a
    index = np.arange(n)
    rows = max(1, PAIRS_PER_BLOCK // max(n, 1))
    for first in range(0, n, rows):
        i = index[first : first + rows, None]
        edge_i, edge_j = d[i[:, 0], None], d[None]
        crosses = (_cross(edge_i, a[None] - a[i]) * _cross(edge_i, b[None] - a[i]) < 0) & (
            _cross(edge_j, a[i] - a[None]) * _cross(edge_j, b[i] - a[None]) < 0
        )
        gap = np.abs(i - index[None])
        if np.any(crosses & (gap > 1) & (gap != n - 1)):
            return True
    return False
