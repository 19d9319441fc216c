"""The TG-43 consensus source data shipped with ribbonplan, one folder per source.

Each folder ``ribbonplan/dose/sources/<id>/`` holds the AAPM/ESTRO HEBD consensus dataset of
one HDR source as copied from the shared reference (files unchanged, citations in
``source.yaml``): ``source.yaml`` (name, dose-rate constant Lambda in cGy h^-1 U^-1, active
length L in cm), ``radial_dose.csv`` (columns ``r_cm,g_L``), ``anisotropy.csv`` (a first row
``r_cm\\theta_deg`` and the theta values in degrees, then one row per r in cm) and
``anisotropy_flags.csv`` (which cells the HEBD authors interpolated; not used for dose).
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass
from importlib import resources
from importlib.abc import Traversable

import numpy as np
import yaml

from ribbonplan import checks
from ribbonplan.errors import InputError
from ribbonplan.reading import YAML_LOADER


@dataclass(frozen=True, eq=False)
class Source:
    """One source model's TG-43 data (arrays are read-only).

    Attributes:
        id: folder name, e.g. ``vs2000``.
        name: the model's name, e.g. ``Varian VariSource VS2000 HDR``.
        manufacturer: the source's manufacturer, e.g. ``Varian Medical Systems``.
        isotope: the isotope, e.g. ``Ir-192``.
        half_life_days: the isotope's half-life, in days.
        dose_rate_constant: Lambda in cGy h^-1 U^-1.
        active_length_cm: L of the line-source geometry factor, in cm.
        radial_r_cm: (K,) strictly increasing radii of g_L, in cm.
        radial_g: (K,) g_L at ``radial_r_cm``, dimensionless.
        anisotropy_r_cm: (P,) strictly increasing radii of F, in cm.
        anisotropy_theta_deg: (Q,) strictly increasing polar angles of F, 0 to 180 degrees.
        anisotropy: (P, Q) F(r, theta), dimensionless.
        source_length_cm: the source capsule's length, cm (``source.yaml``'s
            ``physical_dimensions_single_source.source_length_cm``; the active length when
            it gives none).
    """

    id: str
    name: str
    manufacturer: str
    isotope: str
    half_life_days: float
    dose_rate_constant: float
    active_length_cm: float
    radial_r_cm: np.ndarray
    radial_g: np.ndarray
    anisotropy_r_cm: np.ndarray
    anisotropy_theta_deg: np.ndarray
    anisotropy: np.ndarray
    source_length_cm: float

    @property
    def tip_offset_mm(self) -> float:
        """The least distance (mm) from a channel's closed end to the source's centre: half
        the capsule (at least half the active length) and :data:`END_PLUG_MM`."""
        half = max(self.source_length_cm, self.active_length_cm) * 10.0 / 2.0
        return half + END_PLUG_MM


#: The end plug (mm) between a channel's closed end and the tip of the source capsule: the
#: closing wall of the catheter, which the printed channel's end holds.
END_PLUG_MM = 1.0


def _folder() -> Traversable:
    return resources.files("ribbonplan.dose") / "sources"


def source_ids() -> list[str]:
    """Ids of the sources shipped with ribbonplan, sorted (e.g. ``['gammamed-plus-hdr',
    'vs2000']``)."""
    return sorted(entry.name for entry in _folder().iterdir() if (entry / "source.yaml").is_file())


@functools.cache
def load_source(source_id: str) -> Source:
    """The shipped source ``source_id``; :class:`InputError` naming the known ids if there is
    none of that id, or naming the file and the problem if one of its files is malformed.
    Read once per process (the data are read-only); errors are not cached."""
    known = source_ids()
    if source_id not in known:
        raise InputError("source", f"unknown source {source_id!r}; known: {', '.join(known)}")
    folder = _folder() / source_id
    meta = _read_meta(folder / "source.yaml", source_id)
    radial_r, radial_g = _read_radial(folder / "radial_dose.csv", source_id)
    r_cm, theta_deg, table = _read_anisotropy(folder / "anisotropy.csv", source_id)
    for array in (radial_r, radial_g, r_cm, theta_deg, table):
        array.setflags(write=False)
    return Source(
        id=source_id,
        **meta,
        radial_r_cm=radial_r,
        radial_g=radial_g,
        anisotropy_r_cm=r_cm,
        anisotropy_theta_deg=theta_deg,
        anisotropy=table,
    )


def _where(source_id: str, file: str) -> str:
    return f"source {source_id}: {file}"


def _read_meta(path: Traversable, source_id: str) -> dict[str, str | float]:
    """The :class:`Source` fields ``source.yaml`` gives: ``name``, ``manufacturer``,
    ``isotope``, ``half_life_days``, ``dose_rate_constant`` (Lambda, cGy h^-1 U^-1),
    ``active_length_cm`` (L) and ``source_length_cm`` (the capsule's length)."""
    where = _where(source_id, "source.yaml")
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=YAML_LOADER)
        texts = {key: str(data[key]) for key in ("name", "manufacturer", "isotope")}
        numbers = {
            "half_life_days": float(data["half_life_days"]),
            "dose_rate_constant": float(data["dose_rate_constant"]["value"]),
            "active_length_cm": float(data["active_length_cm"]),
        }
        dimensions = data.get("physical_dimensions_single_source") or {}
        numbers["source_length_cm"] = float(
            dimensions.get("source_length_cm", numbers["active_length_cm"])
        )
    except (OSError, yaml.YAMLError) as error:
        raise InputError(where, f"unreadable: {error}") from None
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise InputError(
            where,
            "needs name, manufacturer, isotope, half_life_days, dose_rate_constant.value and "
            f"active_length_cm ({error})",
        ) from None
    for label, value in numbers.items():
        if not math.isfinite(value) or value <= 0:
            raise InputError(f"{where}: {label}", f"must be a positive number, got {value}")
    return {**texts, **numbers}


def _read_rows(path: Traversable, where: str) -> list[list[str]]:
    try:
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    except (OSError, csv.Error) as error:
        raise InputError(where, f"unreadable: {error}") from None
    rows = [row for row in rows if row]
    if len(rows) < 3:
        raise InputError(where, "needs a header and at least two rows")
    return rows


def _numbers(cells: list[str], where: str) -> np.ndarray:
    """The numbers of ``cells``, each a finite decimal (:func:`ribbonplan.checks.decimal`)."""
    return np.array([checks.decimal(cell, where) for cell in cells])


def _axis(values: np.ndarray, where: str, low: float, high: float) -> np.ndarray:
    if np.any(np.diff(values) <= 0) or values[0] < low or values[-1] > high:
        raise InputError(where, f"must increase strictly within [{low:g}, {high:g}]")
    return values


def _read_radial(path: Traversable, source_id: str) -> tuple[np.ndarray, np.ndarray]:
    """(r in cm, g_L) from ``radial_dose.csv``, both (K,)."""
    where = _where(source_id, "radial_dose.csv")
    rows = _read_rows(path, where)
    if [cell.strip() for cell in rows[0]] != ["r_cm", "g_L"]:
        raise InputError(where, f"header must be r_cm,g_L, got {','.join(rows[0])}")
    if any(len(row) != 2 for row in rows[1:]):
        raise InputError(where, "every row needs two values (r_cm, g_L)")
    table = _numbers([cell for row in rows[1:] for cell in row], where).reshape(-1, 2)
    r_cm = _axis(table[:, 0], f"{where}: r_cm", 0.0, math.inf)
    if np.any(table[:, 1] <= 0):
        raise InputError(f"{where}: g_L", "must be positive")
    return r_cm, table[:, 1]


def _read_anisotropy(
    path: Traversable, source_id: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r (P,) in cm, theta (Q,) in degrees, F (P, Q)) from ``anisotropy.csv``."""
    where = _where(source_id, "anisotropy.csv")
    rows = _read_rows(path, where)
    if rows[0][0].strip() != "r_cm\\theta_deg":
        raise InputError(where, "first cell must be r_cm\\theta_deg")
    theta = _axis(_numbers(rows[0][1:], f"{where}: theta"), f"{where}: theta", 0.0, 180.0)
    if theta[0] != 0.0 or theta[-1] != 180.0:
        raise InputError(f"{where}: theta", "must run from 0 to 180 degrees")
    if any(len(row) != len(theta) + 1 for row in rows[1:]):
        raise InputError(where, f"every row needs r and {len(theta)} values of F")
    table = _numbers([cell for row in rows[1:] for cell in row], where).reshape(len(rows) - 1, -1)
    r_cm = _axis(table[:, 0], f"{where}: r_cm", 0.0, math.inf)
    if np.any(table[:, 1:] < 0):
        raise InputError(f"{where}: F", "must be non-negative")
    return r_cm, theta, table[:, 1:]
