"""What every DICOM object of ``ribbonplan dicom`` shares: the study (UIDs, dates, patient),
the modules common to all of them, the patient coordinate system and writing a file.

**Coordinates.** Scenario coordinates are RAS millimetres (as the 3D Slicer markups and
``dose.nrrd`` of ribbonplan take them); DICOM's patient coordinate system is LPS, so a scenario
point ``(x, y, z)`` is written as the patient point ``(-x, -y, z)`` (:func:`to_patient`), and
3D Slicer, which turns LPS back into RAS, shows every object where the markups and the STL are.
Images are axial with the standard orientation (rows along +x, columns along +y of LPS).

**UIDs** come from :func:`pydicom.uid.generate_uid` (pydicom's root and a random suffix): one
study, one frame of reference shared by every object, one series per object (the CT images
share theirs). **Patient data** are never invented: the defaults name the phantom
(:data:`PHANTOM`) and leave birth date and sex empty.

**Text.** Every dataset's Specific Character Set is ``ISO_IR 192`` (UTF-8, :data:`CHARACTER_SET`),
which holds any name (Japanese, Cyrillic, ...). The strings a caller gives (patient, machine)
are checked by :func:`check_text` so that they read back exactly: no backslash (DICOM's value
separator), no control character, no leading or trailing space and DICOM's length per VR.
"""

from __future__ import annotations

import datetime
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from pydicom import filewriter
from pydicom.charset import convert_encodings, default_encoding
from pydicom.datadict import tag_for_keyword
from pydicom.dataelem import RawDataElement
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.filebase import DicomBytesIO
from pydicom.filereader import read_dataset
from pydicom.tag import Tag
from pydicom.uid import PYDICOM_IMPLEMENTATION_UID, ImplicitVRLittleEndian, generate_uid
from pydicom.valuerep import MAX_VALUE_LEN, DSfloat

from ribbonplan import __version__
from ribbonplan.errors import InputError

#: Patient ID when none is given: the implant is a phantom, not a patient.
PHANTOM = "ribbonplan phantom"
#: Patient's Name when none is given (PN: family name ``ribbonplan``, given name ``phantom``).
PHANTOM_NAME = "ribbonplan^phantom"
MANUFACTURER = "ribbonplan"
#: Digits after the decimal point of decimal strings (DS): 0.1 um, within DS's 16 characters.
DS_DECIMALS = 4
#: Magnitude below which a value with :data:`DS_DECIMALS` decimals fits in DS's 16 characters
#: (sign, 10 digits, point, 4 decimals).
DS_LIMIT = 1e10

CT_IMAGE_STORAGE = "1.2.840.10008.5.1.4.1.1.2"
RT_STRUCTURE_SET_STORAGE = "1.2.840.10008.5.1.4.1.1.481.3"
RT_PLAN_STORAGE = "1.2.840.10008.5.1.4.1.1.481.5"
RT_DOSE_STORAGE = "1.2.840.10008.5.1.4.1.1.481.2"

#: Specific Character Set of every dataset: UTF-8, which holds every name.
CHARACTER_SET = "ISO_IR 192"
#: Most characters of a Person Name's component group (``=`` separates at most
#: :data:`PN_GROUPS`, ``^`` at most :data:`PN_COMPONENTS` components in each), PS3.5 6.2.
PN_GROUP_LENGTH = 64
PN_GROUPS = 3
PN_COMPONENTS = 5

#: The tag (FFFE,E000) that starts a sequence item, little endian.
ITEM_TAG = b"\xfe\xff\x00\xe0"

#: Series numbers, one per object.
SERIES_NUMBERS = {"CT": 1, "RTSTRUCT": 2, "RTPLAN": 3, "RTDOSE": 4}


def to_patient(points: ArrayLike) -> np.ndarray:
    """(..., 3) scenario points (RAS, mm) as DICOM patient points (LPS, mm): ``(-x, -y, z)``;
    the map is its own inverse."""
    return np.asarray(points, dtype=float) * np.array([-1.0, -1.0, 1.0])


def decimals(values: ArrayLike) -> list[float]:
    """Flat list of ``values`` rounded to :data:`DS_DECIMALS` decimals, for a DS attribute."""
    return _rounded(values).tolist()


def _rounded(values: ArrayLike) -> np.ndarray:
    """(n,) the flat ``values`` rounded to :data:`DS_DECIMALS` decimals (no -0.0)."""
    return np.round(np.asarray(values, dtype=float).ravel(), DS_DECIMALS) + 0.0


def decimal_bytes(keyword: str, values: ArrayLike) -> bytes:
    """The value of a DS attribute (``keyword``, for the error) of the flat ``values`` as
    :func:`decimals` rounds them: the strings pydicom writes for those floats (``repr``),
    joined by backslashes and padded to even length.

    Raises:
        ValueError: a value is not finite or not under :data:`DS_LIMIT` in magnitude.
    """
    rounded = _rounded(values)
    if not np.all(np.abs(rounded) < DS_LIMIT):
        raise ValueError(f"{keyword}: a value is not finite or not under {DS_LIMIT:g}")
    return _even("\\".join(map(repr, rounded.tolist())).encode("ascii"), b" ")


def encoded_element(keyword: str, value: bytes) -> bytes:
    """The data element ``keyword`` of the (even-length, already padded) ``value`` in
    Implicit VR Little Endian: group, element, 4-byte length, value."""
    tag = tag_for_keyword(keyword)
    return struct.pack("<HHI", tag >> 16, tag & 0xFFFF, len(value)) + value


def encoded_text(keyword: str, text: str) -> bytes:
    """The element ``keyword`` of a text value (CS, IS) of ASCII ``text``, padded with a
    space to even length."""
    return encoded_element(keyword, _even(text.encode("ascii"), b" "))


def encoded_uid(keyword: str, uid: str) -> bytes:
    """The element ``keyword`` of the UID ``uid``, padded with a NUL to even length."""
    return encoded_element(keyword, _even(uid.encode("ascii"), b"\0"))


def encoded_sequence(keyword: str, items: list[bytes]) -> bytes:
    """The sequence element ``keyword`` of the encoded ``items`` (each the concatenated
    elements of one item, in tag order), with defined lengths as pydicom writes them."""
    body = b"".join(ITEM_TAG + struct.pack("<I", len(item)) + item for item in items)
    return encoded_element(keyword, body)


def set_raw_sequence(item: Dataset, keyword: str, items: list[bytes]) -> None:
    """Set the sequence ``keyword`` of the sequence item ``item`` to the encoded ``items``
    (:func:`encoded_sequence`) as one raw element of the Implicit VR Little Endian
    :func:`write_dataset` writes. ``item`` is marked as of that encoding so that pydicom
    writes the bytes as they are (with :func:`keep_raw_elements` on the top-level dataset);
    reading the attribute back parses the items. Thousands of contours then cost one
    element, not a dataset each."""
    body = encoded_sequence(keyword, items)[8:]
    tag = Tag(tag_for_keyword(keyword))
    item[tag] = RawDataElement(tag, "SQ", len(body), body, 0, True, True)
    item.set_original_encoding(True, True, default_encoding)


def keep_raw_elements(ds: Dataset) -> None:
    """Mark the top-level dataset ``ds`` as already in the encoding :func:`write_dataset`
    writes (Implicit VR Little Endian, its Specific Character Set), as pydicom's
    ``set_original_encoding`` allows for a dataset with raw elements. pydicom then writes
    its raw elements and those of its sequence items (:func:`set_raw_sequence`,
    :func:`encoded_once`) as they are, instead of parsing every one to correct ambiguous
    VRs, of which ``ds`` must have none (an RT Structure Set has none; a CT image has none
    when its Pixel Data is set as OW)."""
    ds.set_original_encoding(True, True, convert_encodings(ds.SpecificCharacterSet))


def encoded_once(ds: Dataset) -> Dataset:
    """``ds`` encoded by pydicom in Implicit VR Little Endian and read back: a dataset of the
    same attributes as raw elements, which pydicom writes as they are (with
    :func:`keep_raw_elements`). A copy of its elements, ``Dataset(dict(shared.items()))``,
    then costs nothing to build or write for what many datasets share."""
    buffer = DicomBytesIO()
    buffer.is_little_endian, buffer.is_implicit_VR = True, True
    filewriter.write_dataset(buffer, ds)
    buffer.seek(0)
    return read_dataset(buffer, is_implicit_VR=True, is_little_endian=True)


def _even(value: bytes, pad: bytes) -> bytes:
    return value + pad * (len(value) % 2)


def decimal(value: float) -> DSfloat:
    """``value`` as one decimal string (DS) within DS's 16 characters (pydicom's auto format:
    as many significant digits as fit)."""
    return DSfloat(float(value), auto_format=True)


@dataclass(frozen=True)
class Study:
    """The study every object belongs to.

    Attributes:
        patient_id: Patient ID (LO, at most 64 characters).
        patient_name: Patient's Name (PN).
        description: Study Description (the scenario's name).
        study_uid: Study Instance UID.
        frame_of_reference_uid: Frame of Reference UID shared by every object.
        when: the date and time written as study, series, content and plan dates.
    """

    patient_id: str = PHANTOM
    patient_name: str = PHANTOM_NAME
    description: str = ""
    study_uid: str = field(default_factory=generate_uid)
    frame_of_reference_uid: str = field(default_factory=generate_uid)
    when: datetime.datetime = field(default_factory=datetime.datetime.now)

    @property
    def date(self) -> str:
        """DICOM date (DA), ``YYYYMMDD``."""
        return self.when.strftime("%Y%m%d")

    @property
    def time(self) -> str:
        """DICOM time (TM), ``HHMMSS``."""
        return self.when.strftime("%H%M%S")


def check_text(value: str, vr: str, name: str) -> str:
    """``value`` if it reads back exactly as a DICOM value of ``vr`` (``SH``, ``LO`` or
    ``PN``) in :data:`CHARACTER_SET`: one value (no backslash), printable characters only (no
    control character), no leading or trailing space (DICOM drops them), at most pydicom's
    ``MAX_VALUE_LEN`` characters (SH 16, LO 64) or, for a PN, at most :data:`PN_GROUPS`
    component groups of :data:`PN_GROUP_LENGTH` characters and :data:`PN_COMPONENTS`
    components each.

    Raises:
        InputError: naming ``name`` and the first problem found.
    """
    if not isinstance(value, str):
        raise InputError(name, f"must be a string (DICOM {vr}), got {value!r}")
    if "\\" in value:
        raise InputError(name, "has a backslash, which DICOM reads as a second value")
    bad = next((char for char in value if not char.isprintable()), None)
    if bad is not None:
        raise InputError(
            name, f"has the control or unprintable character {bad!r}, which DICOM {vr} forbids"
        )
    if value != value.strip(" "):
        raise InputError(name, "begins or ends with a space, which DICOM drops")
    if vr == "PN":
        _check_person_name(value, name)
    elif len(value) > MAX_VALUE_LEN[vr]:
        raise InputError(
            name, f"has {len(value)} characters, more than DICOM {vr}'s {MAX_VALUE_LEN[vr]}"
        )
    return value


def _check_person_name(value: str, name: str) -> None:
    """InputError naming ``name`` for a PN of too many component groups or components, or a
    component group of too many characters."""
    groups = value.split("=")
    if len(groups) > PN_GROUPS:
        raise InputError(
            name, f"has {len(groups)} component groups (=), more than DICOM PN's {PN_GROUPS}"
        )
    for group in groups:
        if len(group) > PN_GROUP_LENGTH:
            raise InputError(
                name,
                f"has a component group of {len(group)} characters, more than DICOM PN's "
                f"{PN_GROUP_LENGTH}",
            )
        if group.count("^") >= PN_COMPONENTS:
            raise InputError(
                name,
                f"has {group.count('^') + 1} components (^) in a group, more than DICOM PN's "
                f"{PN_COMPONENTS}",
            )


def base_dataset(
    study: Study, modality: str, sop_class_uid: str, series_uid: str, description: str
) -> Dataset:
    """A dataset with the SOP Common, Patient, General Study, General Series (or the RT
    Series), Frame of Reference and General Equipment modules filled in, and a new SOP
    Instance UID."""
    ds = Dataset()
    ds.SOPClassUID = sop_class_uid
    ds.SOPInstanceUID = generate_uid()
    ds.SpecificCharacterSet = CHARACTER_SET
    ds.InstanceCreationDate, ds.InstanceCreationTime = study.date, study.time
    ds.PatientName, ds.PatientID = study.patient_name, study.patient_id
    ds.PatientBirthDate, ds.PatientSex = "", ""
    ds.StudyInstanceUID, ds.StudyID = study.study_uid, "1"
    ds.StudyDate, ds.StudyTime = study.date, study.time
    ds.StudyDescription = study.description[:64]
    ds.ReferringPhysicianName, ds.AccessionNumber = "", ""
    ds.Modality, ds.SeriesInstanceUID = modality, series_uid
    ds.SeriesNumber = SERIES_NUMBERS[modality]
    ds.SeriesDate, ds.SeriesTime = study.date, study.time
    ds.SeriesDescription = description
    ds.OperatorsName = ""
    ds.FrameOfReferenceUID = study.frame_of_reference_uid
    ds.PositionReferenceIndicator = ""
    ds.Manufacturer, ds.ManufacturerModelName = MANUFACTURER, MANUFACTURER
    ds.SoftwareVersions = __version__
    ds.InstitutionName = ""
    return ds


def write_dataset(ds: Dataset, path: Path) -> None:
    """Write ``ds`` as a DICOM Part 10 file at ``path`` in Implicit VR Little Endian, the
    transfer syntax every DICOM application reads, whose 4-byte lengths also hold a contour
    of more than 64 kB (explicit VR gives a DS value 2 bytes of length)."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = ds.SOPClassUID
    meta.MediaStorageSOPInstanceUID = ds.SOPInstanceUID
    meta.TransferSyntaxUID = ImplicitVRLittleEndian
    meta.ImplementationClassUID = PYDICOM_IMPLEMENTATION_UID
    meta.ImplementationVersionName = f"RIBBONPLAN_{__version__}"[:16]
    ds.file_meta = meta
    ds.save_as(path, enforce_file_format=True)


def referenced(sop_class_uid: str, sop_instance_uid: str) -> Dataset:
    """A sequence item referencing one SOP instance."""
    item = Dataset()
    item.ReferencedSOPClassUID = sop_class_uid
    item.ReferencedSOPInstanceUID = sop_instance_uid
    return item
