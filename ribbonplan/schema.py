"""Pydantic models of the scenario format ``ribbonplan/scenario-1`` (see ``FORMATS.md``).

These models check the structure of a scenario file field by field: unknown keys, missing
fields, numbers given as strings or booleans, non-finite numbers, non-positive sizes and
limits, zero-length or non-perpendicular start frames. Geometric checks that need meshes
(watertightness, containment, overlaps) live in :mod:`ribbonplan.io.scenario`. Lengths are
millimetres, angles radians.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)

from ribbonplan.limits import MIN_AIR_KERMA, MIN_LUMEN, MIN_SIZE
from ribbonplan.tolerances import PERPENDICULAR_TOLERANCE

#: A number written as a number: strings such as ``"0.5"`` and booleans are refused.
Number = Annotated[float, Field(strict=True)]
Vec3 = tuple[Number, Number, Number]
Positive = Annotated[float, Field(gt=0, strict=True)]
NonNegative = Annotated[float, Field(ge=0, strict=True)]
#: A size of a solid, an entry region or a channel (mm): at least
#: :data:`~ribbonplan.limits.MIN_SIZE`.
Size = Annotated[float, Field(ge=MIN_SIZE, strict=True)]


def _printable_name(name: str) -> str:
    """``name`` unless it has a control or other unprintable character (a terminal would run
    an escape sequence, a line break would split a line of output)."""
    bad = next((char for char in name if not char.isprintable()), None)
    if bad is not None:
        raise ValueError(
            f"has the control or unprintable character {bad!r} (names are printed; give "
            "printable characters only)"
        )
    return name


#: A name (of the scenario, a ribbon, an organ, a source): at least one character, all of
#: them printable (no control character).
Name = Annotated[str, Field(min_length=1), AfterValidator(_printable_name)]


class Strict(BaseModel):
    """Base model: unknown keys and non-finite numbers are errors; instances are frozen."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


#: Shortest direction vector accepted (any unit): shorter ones lose their direction to rounding.
MIN_DIRECTION_LENGTH = 1e-9


def _require_nonzero(value: Vec3) -> Vec3:
    if math.hypot(*value) < MIN_DIRECTION_LENGTH:
        raise ValueError("has zero length" if not any(value) else "is too short to be a direction")
    return value


class BoxShape(Strict):
    """Axis-aligned or rotated box; ``rotation`` rows form a 3x3 matrix whose columns are the
    box axes in world coordinates (identity if absent)."""

    center: Vec3
    size: tuple[Size, Size, Size]
    rotation: tuple[Vec3, Vec3, Vec3] | None = None

    @field_validator("rotation")
    @classmethod
    def _orthonormal(cls, value: tuple[Vec3, Vec3, Vec3] | None):
        if value is None:
            return value
        matrix = np.asarray(value, dtype=float)
        if not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-6):
            raise ValueError("is not orthonormal (R R^T differs from I by more than 1e-6)")
        if np.linalg.det(matrix) < 0:
            raise ValueError("is a reflection (determinant -1), not a rotation")
        return value


class CylinderShape(Strict):
    """Solid cylinder; ``center`` is the midpoint of its axis segment of length ``height``."""

    center: Vec3
    axis: Vec3
    radius: Size
    height: Size

    _nonzero_axis = field_validator("axis")(_require_nonzero)


class SphereShape(Strict):
    """Solid ball."""

    center: Vec3
    radius: Size


class MeshShape(Strict):
    """Closed triangle mesh read from ``path`` (STL, OBJ or PLY), relative to the scenario."""

    path: str = Field(min_length=1)


class Shape(Strict):
    """Exactly one of ``box``, ``cylinder``, ``sphere``, ``mesh`` or ``union``."""

    box: BoxShape | None = None
    cylinder: CylinderShape | None = None
    sphere: SphereShape | None = None
    mesh: MeshShape | None = None
    union: list[Shape] | None = Field(default=None, min_length=1)

    @model_validator(mode="after")
    def _exactly_one(self) -> Shape:
        given = [key for key in SHAPE_KEYS if getattr(self, key) is not None]
        if len(given) != 1:
            raise ValueError(
                f"a shape needs exactly one of {', '.join(SHAPE_KEYS)}; got "
                + (", ".join(given) if given else "none")
            )
        return self

    @property
    def kind(self) -> str:
        """The shape's key: ``box``, ``cylinder``, ``sphere``, ``mesh`` or ``union``."""
        return next(key for key in SHAPE_KEYS if getattr(self, key) is not None)


SHAPE_KEYS = ("box", "cylinder", "sphere", "mesh", "union")


class ExitAngle(Strict):
    """Common field of entry regions: the largest angle (rad) between the last tangent and
    the outward normal, in (0, pi/2]."""

    max_exit_angle: Annotated[float, Field(gt=0, le=math.pi / 2 + 1e-12, strict=True)] = math.pi / 2


class DiskEntry(ExitAngle):
    """Disk of ``radius`` centred at ``center``; ``normal`` points out of the implant."""

    center: Vec3
    normal: Vec3
    radius: Size

    _nonzero_normal = field_validator("normal")(_require_nonzero)


class RectangleEntry(ExitAngle):
    """Rectangle centred at ``center``, side ``size[0]`` along ``u``, ``size[1]`` along
    ``normal x u``; ``normal`` points out of the implant and must be perpendicular to ``u``."""

    center: Vec3
    normal: Vec3
    u: Vec3
    size: tuple[Size, Size]

    _nonzero = field_validator("normal", "u")(_require_nonzero)

    @model_validator(mode="after")
    def _u_in_plane(self) -> RectangleEntry:
        cosine = _cosine(self.normal, self.u)
        if abs(cosine) > PERPENDICULAR_TOLERANCE:
            raise ValueError(
                f"u is not perpendicular to normal (normalised dot product {cosine:.3g})"
            )
        return self


class Entry(Strict):
    """Exactly one of ``disk`` or ``rectangle``."""

    disk: DiskEntry | None = None
    rectangle: RectangleEntry | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Entry:
        if (self.disk is None) == (self.rectangle is None):
            raise ValueError("entry needs exactly one of disk or rectangle")
        return self


class Channel(Strict):
    """Channel pitch (width along the binormal) and ribbon thickness (along the normal), mm."""

    pitch: Size
    thickness: Size


class Limits(Strict):
    """Bounds on each step and on the totals (mm, 1/mm, rad)."""

    max_step: Positive
    max_curvature: Positive
    max_torsion: Positive
    max_total_curvature: Positive
    max_total_torsion: Positive


class Weights(Strict):
    """Objective weights alpha_kappa (curvature) and alpha_tau (torsion)."""

    curvature: NonNegative = 1.0
    torsion: NonNegative = 1.0


class Coverage(Strict):
    """Spacing (mm) of the tumour-point grid used by coverage."""

    grid: Positive = 1.0


class Printing(Strict):
    """The printing profile (mm): the catheter threaded through each channel, the lumen cut
    for it (at least the catheter; both at least :data:`~ribbonplan.limits.MIN_LUMEN`) and
    the least wall the printer prints reliably."""

    catheter: Annotated[float, Field(ge=MIN_LUMEN, strict=True)] = 1.65
    lumen: Annotated[float, Field(ge=MIN_LUMEN, strict=True)] = 1.75
    min_wall: Positive = 0.6

    @model_validator(mode="after")
    def _catheter_fits(self) -> Printing:
        if self.lumen < self.catheter:
            raise ValueError(
                f"lumen {self.lumen} mm is narrower than the catheter {self.catheter} mm"
            )
        return self


class StartPose(Strict):
    """Start pose: cross-section centre, tangent (towards the entry) and binormal (width)."""

    position: Vec3
    tangent: Vec3
    binormal: Vec3

    _nonzero = field_validator("tangent", "binormal")(_require_nonzero)

    @model_validator(mode="after")
    def _perpendicular(self) -> StartPose:
        cosine = _cosine(self.tangent, self.binormal)
        if abs(cosine) > PERPENDICULAR_TOLERANCE:
            raise ValueError(
                f"binormal is not perpendicular to tangent (normalised dot product {cosine:.3g})"
            )
        return self


class Ribbon(Strict):
    """One ribbon: its name, channel count, start pose and dwell-segment length (mm)."""

    name: Name
    channels: Annotated[int, Field(ge=1, strict=True)]
    start: StartPose
    dwell_length: NonNegative = 0.0


class Organ(Strict):
    """An organ at risk: a named shape (usually outside the implant) whose dose is reported,
    with an optional limit (Gy) on D2cc, the least dose of its hottest 2 cm^3."""

    name: Name
    shape: Shape
    d2cc: Positive | None = None


class Design(Strict):
    """The design block: what ``ribbonplan design`` may place (FORMATS.md, "Design").

    Attributes:
        max_ribbons: most dwell groups (ribbons) to place.
        channels: least and most channels per ribbon.
        dwell_length: dwell segment length (mm), or its least and most.
        prescription: Gy to the tumours.
        source: the TG-43 source model's id.
        air_kerma: S_K in U, at least :data:`~ribbonplan.limits.MIN_AIR_KERMA`.
    """

    max_ribbons: Annotated[int, Field(ge=1, strict=True)] = 8
    channels: tuple[
        Annotated[int, Field(ge=1, strict=True)], Annotated[int, Field(ge=1, strict=True)]
    ] = (1, 6)
    dwell_length: Positive | tuple[Positive, Positive] = 15.0
    prescription: Positive = 7.0
    source: Name = "vs2000"
    air_kerma: Annotated[float, Field(ge=MIN_AIR_KERMA, strict=True)] = 40700.0

    @model_validator(mode="after")
    def _ranges(self) -> Design:
        least, most = self.channels
        if least > most:
            raise ValueError(f"channels [{least}, {most}]: the least is more than the most")
        if isinstance(self.dwell_length, tuple) and self.dwell_length[0] > self.dwell_length[1]:
            raise ValueError(
                f"dwell_length {list(self.dwell_length)}: the least is more than the most"
            )
        return self

    @property
    def dwell_lengths(self) -> tuple[float, float]:
        """(least, most) dwell segment length (mm)."""
        length = self.dwell_length
        return tuple(length) if isinstance(length, tuple) else (length, length)


class Scenario(Strict):
    """A whole scenario file, ``format: ribbonplan/scenario-1``: ribbons to plan, or none
    and a design block for ``ribbonplan design`` to place them."""

    format: Literal["ribbonplan/scenario-1"]
    name: Name
    note: str | None = None
    units: Literal["mm"]
    implant: Shape
    entry: Entry
    obstacles: list[Shape] = Field(default_factory=list)
    tumors: list[Shape] = Field(default_factory=list)
    organs: list[Organ] = Field(default_factory=list)
    channel: Channel
    clearance: NonNegative
    limits: Limits
    weights: Weights = Field(default_factory=Weights)
    coverage: Coverage = Field(default_factory=Coverage)
    printing: Printing = Field(default_factory=Printing)
    ribbons: list[Ribbon] = Field(default_factory=list)
    design: Design | None = None

    @model_validator(mode="after")
    def _ribbons_or_design(self) -> Scenario:
        if not self.ribbons and self.design is None:
            raise ValueError("needs ribbons, or a design block for ribbonplan design")
        if self.ribbons and self.design is not None:
            raise ValueError(
                "has both ribbons and a design block: ribbonplan design places the ribbons; "
                "give one or the other"
            )
        return self

    @field_validator("ribbons")
    @classmethod
    def _unique_names(cls, ribbons: list[Ribbon]) -> list[Ribbon]:
        seen: set[str] = set()
        for ribbon in ribbons:
            if ribbon.name in seen:
                raise ValueError(f"ribbon name {ribbon.name!r} is used twice")
            seen.add(ribbon.name)
        return ribbons

    @field_validator("organs")
    @classmethod
    def _unique_organs(cls, organs: list[Organ]) -> list[Organ]:
        first: dict[str, int] = {}
        for i, organ in enumerate(organs):
            if organ.name in first:
                raise ValueError(
                    f"organs[{i}].name {organ.name!r} is the name of organs[{first[organ.name]}] "
                    "too (each organ's dose is reported under its name)"
                )
            first[organ.name] = i
        return organs


def _cosine(a: Vec3, b: Vec3) -> float:
    va, vb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(va @ vb / (np.linalg.norm(va) * np.linalg.norm(vb)))
