"""Plans: the ribbons ribbonplan produces, as plain frozen data (format ``ribbonplan/plan-1``).

One record per ribbon, :class:`RibbonPlan`, for every stage (RRT, SQP, verifier, exporters)
and the file. In memory a ribbon holds its steps ``(s, k, w)``; the plan file holds controls
``(v, kappa, tau)`` held for ``delta``, and :mod:`ribbonplan.io.plan` converts between them
when it writes and reads. Build ribbons with :func:`solved_ribbon` and :func:`failed_ribbon`.
Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ribbonplan.status import FAILED, PARTIAL, SOLVED
from ribbonplan.tolerances import RELATIVE_BOUND_TOLERANCE

if TYPE_CHECKING:
    from ribbonplan.geometry.ribbon import RibbonSpec


class RibbonTotals(NamedTuple):
    """A ribbon's step count, length (mm) and total curvature and torsion (rad)."""

    steps: int
    length: float
    total_curvature: float
    total_torsion: float


@dataclass(frozen=True)
class RibbonPlan:
    """One planned ribbon.

    Attributes:
        name: the scenario ribbon's name.
        status: ``"solved"`` or ``"failed"``.
        channels: channels side by side.
        width: ``channels * pitch`` (mm).
        thickness: extent along the normal (mm).
        dwell_length: length of the dwell segment behind the start (mm).
        poses: (T+1, 4, 4) poses; ``poses[0]`` is the start. Empty (0, 4, 4) when failed.
        steps: (T, 3) rows ``(s, k, w)``: step length (mm), turn and twist angle (rad).
            Empty (0, 3) when failed.
        reason: why a failed ribbon failed; ``None`` when solved.
        extra: further fields written with the ribbon (statistics), JSON-compatible.
    """

    name: str
    status: str
    channels: int
    width: float
    thickness: float
    dwell_length: float
    poses: np.ndarray
    steps: np.ndarray
    reason: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def curvatures(self) -> tuple[np.ndarray, np.ndarray]:
        """(T,) curvature ``k / s`` and (T,) torsion ``w / s`` (1/mm) of every step."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.steps[:, 1] / self.steps[:, 0], self.steps[:, 2] / self.steps[:, 0]

    def totals(self) -> RibbonTotals:
        """Steps, length (mm), total curvature and total torsion (rad); zeros when empty."""
        steps = self.steps
        return RibbonTotals(
            steps=len(steps),
            length=float(steps[:, 0].sum()),
            total_curvature=float(np.abs(steps[:, 1]).sum()),
            total_torsion=float(np.abs(steps[:, 2]).sum()),
        )


#: The fields of a plan ribbon that must be its scenario ribbon's.
SHAPE_FIELDS = ("channels", "width", "thickness", "dwell_length")


def shape_mismatches(ribbon: RibbonPlan, spec: RibbonSpec) -> list[tuple[str, float, float]]:
    """``(field, planned, wanted)`` for every field of :data:`SHAPE_FIELDS` where ``ribbon``
    differs from ``spec`` by more than the contract's relative tolerance (mm for lengths)."""
    found = []
    for name in SHAPE_FIELDS:
        planned, wanted = getattr(ribbon, name), getattr(spec, name)
        if not math.isclose(planned, wanted, rel_tol=RELATIVE_BOUND_TOLERANCE, abs_tol=1e-9):
            found.append((name, planned, wanted))
    return found


def solved_ribbon(
    spec: RibbonSpec, poses: np.ndarray, steps: np.ndarray, extra: dict[str, Any] | None = None
) -> RibbonPlan:
    """The solved ribbon of ``spec`` with (T+1, 4, 4) ``poses`` (mm) and (T, 3) ``steps``
    ``(s, k, w)`` (mm, rad, rad); ``extra`` holds statistics written with it."""
    return RibbonPlan(
        name=spec.name,
        status=SOLVED,
        channels=spec.channels,
        width=spec.width,
        thickness=spec.thickness,
        dwell_length=spec.dwell_length,
        poses=np.asarray(poses, float),
        steps=np.asarray(steps, float).reshape(-1, 3),
        reason=None,
        extra=extra or {},
    )


def failed_ribbon(spec: RibbonSpec, reason: str, extra: dict[str, Any] | None = None) -> RibbonPlan:
    """The failed ribbon of ``spec`` (no poses, no steps) with the ``reason`` it failed."""
    return RibbonPlan(
        name=spec.name,
        status=FAILED,
        channels=spec.channels,
        width=spec.width,
        thickness=spec.thickness,
        dwell_length=spec.dwell_length,
        poses=np.zeros((0, 4, 4)),
        steps=np.zeros((0, 3)),
        reason=reason,
        extra=extra or {},
    )


@dataclass(frozen=True)
class Plan:
    """A whole plan: one :class:`RibbonPlan` per scenario ribbon.

    Attributes:
        scenario: the scenario's name.
        delta: the duration each control of the plan file is held for (the step length is
            ``v * delta``); in memory the ribbons hold steps, so it matters only in the file.
        ribbons: the ribbons, in the scenario's order.
        extra: further top-level fields (statistics of the stages), JSON-compatible.
    """

    scenario: str
    delta: float
    ribbons: tuple[RibbonPlan, ...]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        """``"solved"`` when every ribbon is, ``"failed"`` when none is, else ``"partial"``."""
        solved = [ribbon.status == SOLVED for ribbon in self.ribbons]
        if solved and all(solved):
            return SOLVED
        return PARTIAL if any(solved) else FAILED
