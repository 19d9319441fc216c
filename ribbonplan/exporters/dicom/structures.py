"""The RT Structure Set on the synthetic CT: the implant, each tumour, each organ at risk, each
obstacle and each channel lumen as an ROI, with one closed planar contour per loop where the
ROI's mesh cuts a CT slice (:mod:`.sections`), each referencing its CT image.

ROI names: ``implant``; ``tumour 1``, ``tumour 2``, ... (the scenario's tumours are unnamed;
numbered in its order); each organ's name; ``obstacle 1``, ...; each channel's title as in
``channels.csv`` and the Slicer markups, ``ch07 (t2a[3])``. Interpreted types: the implant
``BRACHY_SRC_APP`` (a source applicator), tumours ``CTV``, organs ``OAR``, obstacles
``AVOIDANCE``, channels ``BRACHY_CHANNEL``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from pydicom.dataset import Dataset
from pydicom.sequence import Sequence
from pydicom.uid import generate_uid

from .common import (
    CT_IMAGE_STORAGE,
    RT_STRUCTURE_SET_STORAGE,
    Study,
    base_dataset,
    referenced,
    set_decimals,
    to_patient,
)
from .sections import section_loops

#: Display colours (RGB 0-255) by interpreted type.
COLOURS = {
    "BRACHY_SRC_APP": (200, 200, 200),
    "CTV": (160, 60, 200),
    "OAR": (230, 160, 40),
    "AVOIDANCE": (220, 40, 40),
    "BRACHY_CHANNEL": (40, 120, 230),
}


@dataclass(frozen=True)
class Roi:
    """One structure.

    Attributes:
        number: ROI Number, 1..N in the order written.
        name: ROI Name.
        kind: RT ROI Interpreted Type (a key of :data:`COLOURS`).
        mesh: the closed surface (mm, scenario coordinates) it outlines.
    """

    number: int
    name: str
    kind: str
    mesh: trimesh.Trimesh


def structure_set(
    rois: list[Roi], images: list[Dataset], heights: np.ndarray, study: Study
) -> Dataset:
    """The RT Structure Set of ``rois`` on the CT ``images`` (one per slice, at the scenario
    heights ``heights`` (mm), ascending)."""
    ds = base_dataset(
        study, "RTSTRUCT", RT_STRUCTURE_SET_STORAGE, generate_uid(), "ribbonplan structures"
    )
    ds.InstanceNumber = 1
    ds.StructureSetLabel = "ribbonplan"
    ds.StructureSetName = study.description[:64]
    ds.StructureSetDate, ds.StructureSetTime = study.date, study.time
    # one item per image, shared by the frame of reference and every contour on the image
    # (items are written, never changed)
    image_items = [referenced(CT_IMAGE_STORAGE, image.SOPInstanceUID) for image in images]
    series_uid = images[0].SeriesInstanceUID
    ds.ReferencedFrameOfReferenceSequence = Sequence(
        [_frame_of_reference(series_uid, image_items, study)]
    )
    ds.StructureSetROISequence = Sequence([_roi_item(roi, study) for roi in rois])
    ds.ROIContourSequence = Sequence([_contours(roi, image_items, heights) for roi in rois])
    ds.RTROIObservationsSequence = Sequence([_observation(roi) for roi in rois])
    ds.ApprovalStatus = "UNAPPROVED"
    return ds


def _frame_of_reference(series_uid: str, image_items: list[Dataset], study: Study) -> Dataset:
    """The frame of reference with the CT series ``series_uid`` and every image of it (the
    items referencing them)."""
    series = Dataset()
    series.SeriesInstanceUID = series_uid
    series.ContourImageSequence = Sequence(image_items)
    study_item = referenced("1.2.840.10008.3.1.2.3.1", study.study_uid)
    study_item.RTReferencedSeriesSequence = Sequence([series])
    item = Dataset()
    item.FrameOfReferenceUID = study.frame_of_reference_uid
    item.RTReferencedStudySequence = Sequence([study_item])
    return item


def _roi_item(roi: Roi, study: Study) -> Dataset:
    item = Dataset()
    item.ROINumber = roi.number
    item.ReferencedFrameOfReferenceUID = study.frame_of_reference_uid
    item.ROIName = roi.name[:64]
    item.ROIGenerationAlgorithm = "AUTOMATIC"
    item.ROIGenerationDescription = "ribbonplan: planar sections of the scenario's mesh"
    return item


def _contours(roi: Roi, image_items: list[Dataset], heights: np.ndarray) -> Dataset:
    """The ROI Contour item: one CLOSED_PLANAR contour per loop of the mesh's sections, each
    referencing its image by ``image_items[k]`` (the item of slice k, at ``heights[k]`` mm)."""
    contours = []
    for k, xy in section_loops(roi.mesh, heights):
        points = to_patient(np.column_stack([xy, np.full(len(xy), heights[k])]))
        contour = Dataset()
        contour.ContourImageSequence = Sequence([image_items[k]])
        contour.ContourGeometricType = "CLOSED_PLANAR"
        contour.NumberOfContourPoints = len(points)
        contour.ContourNumber = len(contours) + 1
        set_decimals(contour, "ContourData", points)
        contours.append(contour)
    item = Dataset()
    item.ROIDisplayColor = list(COLOURS[roi.kind])
    item.ReferencedROINumber = roi.number
    item.ContourSequence = Sequence(contours)
    return item


def _observation(roi: Roi) -> Dataset:
    item = Dataset()
    item.ObservationNumber = roi.number
    item.ReferencedROINumber = roi.number
    item.RTROIInterpretedType = roi.kind
    item.ROIInterpreter = ""
    return item
