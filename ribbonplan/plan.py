"""Plans: the ribbons ribbonplan produces, as plain frozen data (format ``ribbonplan/plan-1``).

Lengths are millimetres, angles radians. Read and write them with :mod:`ribbonplan.io.plan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ribbonplan.kinematics import controls_from_steps, steps_from_controls

SOLVED = "solved"
FAILED = "failed"
PARTIAL = "partial"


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
        controls: (T, 3) rows ``(v, kappa, tau)``: speed (mm per unit time), curvature and
            torsion (1/mm), each held for the plan's ``delta``.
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
    controls: np.ndarray
    reason: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def steps(self, delta: float) -> np.ndarray:
        """(T, 3) per-step ``(s, k, w)``: length (mm), turn and twist angle (rad)."""
        return steps_from_controls(self.controls, delta)

    def totals(self, delta: float) -> RibbonTotals:
        """Steps, length (mm), total curvature and total torsion (rad); zeros when empty."""
        steps = self.steps(delta) if len(self.controls) else np.zeros((0, 3))
        return RibbonTotals(
            steps=len(steps),
            length=float(steps[:, 0].sum()),
            total_curvature=float(np.abs(steps[:, 1]).sum()),
            total_torsion=float(np.abs(steps[:, 2]).sum()),
        )

    @classmethod
    def from_steps(
        cls,
        name: str,
        status: str,
        channels: int,
        width: float,
        thickness: float,
        dwell_length: float,
        poses: np.ndarray,
        steps: np.ndarray,
        delta: float,
        **kwargs: Any,
    ) -> RibbonPlan:
        """Build from per-step ``(s, k, w)`` (converted to controls for the given ``delta``)."""
        controls = controls_from_steps(steps, delta) if len(steps) else np.zeros((0, 3))
        return cls(
            name,
            status,
            channels,
            width,
            thickness,
            dwell_length,
            np.asarray(poses, float),
            controls,
            **kwargs,
        )


@dataclass(frozen=True)
class Plan:
    """A whole plan: one :class:`RibbonPlan` per scenario ribbon.

    Attributes:
        scenario: the scenario's name.
        delta: the duration each control is held for (the step length is ``v * delta``).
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
