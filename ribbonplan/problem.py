"""The planning problem: a validated scenario with its geometry built, as plain frozen data.

Lengths are millimetres, angles radians. Build one with
:func:`ribbonplan.io.scenario.load_scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import trimesh

from ribbonplan.geometry.depth import ImplantDepthBound
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.ribbon import RibbonSpec
from ribbonplan.geometry.shapes import ShapeGeometry
from ribbonplan.geometry.solids import Solid, mesh_solid
from ribbonplan.schema import Limits, Scenario, Weights


@dataclass(frozen=True)
class Problem:
    """Everything the planner, verifier and exporters need.

    Attributes:
        name: the scenario's name.
        source: the scenario file, or ``None`` when built in memory.
        scenario: the validated scenario model (for derived scenarios and reports).
        implant: the implant shape.
        extended_implant: the implant united with the entry region extruded outwards; the
            clearance to the implant wall is measured to this mesh's boundary.
        entry: the entry region.
        obstacles: forbidden regions.
        tumors: target volumes.
        ribbons: the ribbons in the scenario's order.

    The clearance, limits, weights and coverage grid are the scenario's (properties), so there
    is one copy of each.
    """

    name: str
    source: Path | None
    scenario: Scenario
    implant: ShapeGeometry
    extended_implant: trimesh.Trimesh
    entry: EntryRegion
    obstacles: tuple[ShapeGeometry, ...]
    tumors: tuple[ShapeGeometry, ...]
    ribbons: tuple[RibbonSpec, ...]

    @property
    def clearance(self) -> float:
        """Least distance (mm) between ribbons, obstacles and the implant wall; every distance
        a planner or the verifier keeps is resolved from it (:mod:`ribbonplan.tolerances`)."""
        return self.scenario.clearance

    @property
    def limits(self) -> Limits:
        """Step (mm), curvature and torsion (1/mm) bounds and their totals (rad)."""
        return self.scenario.limits

    @property
    def weights(self) -> Weights:
        """Objective weights of squared turn and twist angles."""
        return self.scenario.weights

    @cached_property
    def wall(self) -> Solid:
        """The extended implant as a coal BVH solid, built once on first use (a tree over
        every triangle, 13,000 for implant-fig8) and shared by loader, planners and
        verifier."""
        return mesh_solid(self.extended_implant)

    @cached_property
    def depth_bound(self) -> ImplantDepthBound:
        """The analytic depth bound inside the implant, built once on first use (its slack is
        measured on the implant mesh) and shared by the planner's checks and sampling."""
        return ImplantDepthBound(self.scenario.implant, self.implant.mesh)

    @property
    def coverage_grid(self) -> float:
        """Spacing (mm) of the tumour-point grid."""
        return self.scenario.coverage.grid

    def ribbon(self, name: str) -> RibbonSpec:
        """The ribbon called ``name``; ``KeyError`` if there is none."""
        for ribbon in self.ribbons:
            if ribbon.name == name:
                return ribbon
        raise KeyError(name)
