"""The synthetic CT series: the printed implant voxelised with its material's HU, the lumens as
air and water around it (SlicerSkinMouldGenerator's "fake CT" idea), one axial CT image per
slice.

The voxel centres are the grid points ``voxel * (i, j, k)`` (mm, scenario coordinates) of a box
covering the implant, the tumours, the organs at risk and the obstacles with a margin of
:data:`MARGIN` mm of water; a voxel is inside a mesh as :func:`ribbonplan.geometry.inside.
inside_mask` decides it (trimesh's ray test, made exact and fast). Images are written as LPS
(:func:`~.common.to_patient`): the first pixel of a slice is the voxel of largest scenario
x and y. Pixel values are HU (signed 16 bit, rescale slope 1, intercept 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from pydicom.dataset import Dataset
from pydicom.uid import generate_uid

from ribbonplan.errors import InputError
from ribbonplan.geometry.inside import inside_mask, mark_inside

from .common import (
    CT_IMAGE_STORAGE,
    Study,
    base_dataset,
    decimal,
    decimals,
    encoded_once,
    keep_raw_elements,
    to_patient,
)

#: Water (mm) around everything the structure set outlines.
MARGIN = 5.0
#: HU of the lumens (air) and of the surroundings (water).
AIR_HU, WATER_HU = -1000, 0
#: Default HU of the printing material: a typical value for solid photopolymer resins, whose
#: measured CT numbers lie roughly between +100 and +300 HU depending on the resin and the
#: scanner (``DicomOptions.material_hu`` sets the printer's own).
DEFAULT_MATERIAL_HU = 120
#: The tag of Pixel Data.
PIXEL_DATA = 0x7FE00010


@dataclass(frozen=True)
class CTVolume:
    """The synthetic CT.

    Attributes:
        low: (3,) integer grid coordinates of the first voxel centre: it lies at
            ``voxel * low`` (mm, scenario coordinates).
        voxel: voxel size (mm), the same along x, y and z.
        hu: (nx, ny, nz) int16 CT numbers (HU), indexed along scenario x, y, z.
    """

    low: np.ndarray
    voxel: float
    hu: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """(nx, ny, nz) voxels."""
        return self.hu.shape

    def axis(self, a: int) -> np.ndarray:
        """(n,) voxel-centre coordinates (mm) along scenario axis ``a``, ascending."""
        return self.voxel * (self.low[a] + np.arange(self.shape[a]))


def ct_box(
    meshes: list[trimesh.Trimesh], voxel: float, most: int
) -> tuple[np.ndarray, tuple[int, ...]]:
    """The grid box (``low`` (3,) integer grid coordinates, ``shape`` (3,) voxels) covering the
    bounds of ``meshes`` with :data:`MARGIN` mm around them, voxel size ``voxel`` (mm).

    Raises:
        InputError: naming ``voxel`` when the box has more than ``most`` voxels (counted
            before anything is allocated or converted to integers).
    """
    low = np.min([m.bounds[0] for m in meshes], axis=0) - MARGIN
    high = np.max([m.bounds[1] for m in meshes], axis=0) + MARGIN
    with np.errstate(over="ignore", invalid="ignore"):  # a tiny voxel: inf, refused below
        first, last = np.floor(low / voxel), np.ceil(high / voxel)
        count = float(np.prod(last - first + 1))
    if not count <= most:
        shown = f"{count:,.0f}" if count < 1e15 else f"{count:.3g}"
        raise InputError("voxel", f"{voxel:g} mm gives {shown} voxels, more than {most:,}")
    return first.astype(np.int64), tuple(int(n) for n in last - first + 1)


def synthetic_ct(
    implant: trimesh.Trimesh,
    lumens: list[trimesh.Trimesh],
    box: tuple[np.ndarray, tuple[int, ...]],
    voxel: float,
    material_hu: int,
) -> CTVolume:
    """The CT of the printed implant: ``material_hu`` inside ``implant`` but outside every
    lumen, air in the lumens (their parts inside the implant), water elsewhere, on the grid
    ``box`` (from :func:`ct_box`) of voxel size ``voxel`` (mm)."""
    low, shape = box
    inside = inside_mask(implant, voxel, low, shape)
    lumen = np.zeros(shape, dtype=bool)
    for mesh in lumens:
        mark_inside(lumen, mesh, voxel, low)
    lumen &= inside
    hu = np.full(shape, WATER_HU, dtype=np.int16)
    hu[inside] = material_hu
    hu[lumen] = AIR_HU
    return CTVolume(low, voxel, hu)


def ct_datasets(volume: CTVolume, study: Study, material_hu: int) -> list[Dataset]:
    """One CT Image dataset per slice of ``volume`` (inferior first), in one new series. What
    the slices share is encoded once (:func:`~.common.encoded_once`); each slice adds its
    UID, number, position and pixels."""
    x, y, z = (volume.axis(a) for a in range(3))
    corner = to_patient([x[-1], y[-1], 0.0])  # LPS: the first pixel has the largest x and y
    shared = encoded_once(_shared(volume, study, material_hu))
    datasets = []
    for k, height in enumerate(z):
        ds = Dataset(dict(shared.items()))
        ds.SOPInstanceUID = generate_uid()
        ds.InstanceNumber = k + 1
        ds.ImagePositionPatient = decimals([corner[0], corner[1], height])
        ds.SliceLocation = decimals([height])[0]
        image = volume.hu[::-1, ::-1, k].T
        ds.add_new(PIXEL_DATA, "OW", np.ascontiguousarray(image, dtype="<i2").tobytes())
        keep_raw_elements(ds)
        datasets.append(ds)
    return datasets


def _shared(volume: CTVolume, study: Study, material_hu: int) -> Dataset:
    """The attributes every slice of ``volume``'s new series has: the common modules, the
    image's kind and its pixels' size, format and window."""
    description = f"synthetic CT of the printed implant (material {material_hu} HU)"
    ds = base_dataset(study, "CT", CT_IMAGE_STORAGE, generate_uid(), description)
    del ds.SOPInstanceUID  # each slice's own
    ds.ImageType = ["DERIVED", "SECONDARY", "AXIAL"]
    ds.DerivationDescription = "voxelised from the implant's and the lumens' meshes"
    ds.PatientPosition, ds.Laterality = "HFS", None
    ds.AcquisitionNumber = 1
    ds.ContentDate, ds.ContentTime = study.date, study.time
    ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
    ds.SliceThickness = decimal(volume.voxel)
    ds.PixelSpacing = [decimal(volume.voxel)] * 2
    ds.KVP = ""
    ds.Rows, ds.Columns = volume.shape[1], volume.shape[0]
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    ds.RescaleIntercept, ds.RescaleSlope, ds.RescaleType = 0, 1, "HU"
    ds.WindowCenter, ds.WindowWidth = 0, 2000
    return ds
