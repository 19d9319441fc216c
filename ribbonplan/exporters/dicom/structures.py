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
    decimal_bytes,
    encoded_element,
    encoded_sequence,
    encoded_text,
    encoded_uid,
    keep_raw_elements,
    referenced,
    set_raw_sequence,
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
#: Every contour's Contour Geometric Type element.
CLOSED_PLANAR = encoded_text("ContourGeometricType", "CLOSED_PLANAR")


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
) -> tuple[Dataset, int]:
    """The RT Structure Set of ``rois`` on the CT ``images`` (one per slice, at the scenario
    heights ``heights`` (mm), ascending), and the number of contours it holds."""
    ds = base_dataset(
        study, "RTSTRUCT", RT_STRUCTURE_SET_STORAGE, generate_uid(), "ribbonplan structures"
    )
    ds.InstanceNumber = 1
    ds.StructureSetLabel = "ribbonplan"
    ds.StructureSetName = study.description[:64]
    ds.StructureSetDate, ds.StructureSetTime = study.date, study.time
    # one item per image for the frame of reference (items are written, never changed)
    image_items = [referenced(CT_IMAGE_STORAGE, image.SOPInstanceUID) for image in images]
    series_uid = images[0].SeriesInstanceUID
    ds.ReferencedFrameOfReferenceSequence = Sequence(
        [_frame_of_reference(series_uid, image_items, study)]
    )
    ds.StructureSetROISequence = Sequence([_roi_item(roi, study) for roi in rois])
    references = [_image_reference(image.SOPInstanceUID) for image in images]
    contours = [_contours(roi, references, heights) for roi in rois]
    ds.ROIContourSequence = Sequence([item for item, _ in contours])
    ds.RTROIObservationsSequence = Sequence([_observation(roi) for roi in rois])
    ds.ApprovalStatus = "UNAPPROVED"
    keep_raw_elements(ds)
    return ds, sum(count for _, count in contours)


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


def _image_reference(image_uid: str) -> bytes:
    """The encoded Contour Image Sequence of a contour on the CT image ``image_uid``."""
    item = encoded_uid("ReferencedSOPClassUID", CT_IMAGE_STORAGE)
    item += encoded_uid("ReferencedSOPInstanceUID", image_uid)
    return encoded_sequence("ContourImageSequence", [item])


def _contours(roi: Roi, references: list[bytes], heights: np.ndarray) -> tuple[Dataset, int]:
    """The ROI Contour item and its number of contours: one CLOSED_PLANAR contour per loop of
    the mesh's sections, each referencing its image by ``references[k]`` (the encoded
    Contour Image Sequence of slice k, at ``heights[k]`` mm). The contours are encoded at
    once, as bytes (:func:`~.common.set_raw_sequence`): thousands of them cost one element."""
    contours = []
    for k, xy in section_loops(roi.mesh, heights):
        points = to_patient(np.column_stack([xy, np.full(len(xy), heights[k])]))
        contours.append(
            references[k]
            + CLOSED_PLANAR
            + encoded_text("NumberOfContourPoints", str(len(points)))
            + encoded_text("ContourNumber", str(len(contours) + 1))
            + encoded_element("ContourData", decimal_bytes("ContourData", points))
        )
    item = Dataset()
    item.ROIDisplayColor = list(COLOURS[roi.kind])
    item.ReferencedROINumber = roi.number
    set_raw_sequence(item, "ContourSequence", contours)
    return item, len(contours)


def _observation(roi: Roi) -> Dataset:
    item = Dataset()
    item.ObservationNumber = roi.number
    item.ReferencedROINumber = roi.number
    item.RTROIInterpretedType = roi.kind
    item.ROIInterpreter = ""
    return item
