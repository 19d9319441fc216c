"""What makes a scenario impossible to design, each refused in one line naming the field."""

from __future__ import annotations

import numpy as np

from ribbonplan.dose import load_source
from ribbonplan.errors import InputError
from ribbonplan.evaluation.structures import organ_points
from ribbonplan.geometry.inside import ray_contains
from ribbonplan.problem import Problem


def check_design(problem: Problem) -> None:
    """Refuse a scenario ``ribbonplan design`` cannot work on: no design block, no tumours, an
    unknown source, a dwell segment longer than the implant, an organ overlapping a tumour.

    Raises:
        InputError: naming the field (``design.source``, ``tumors``, ``organs[1] (rectum)``).
    """
    block = problem.scenario.design
    if block is None:
        raise InputError(
            "design",
            "the scenario has no design block (its ribbons are planned with ribbonplan plan)",
        )
    if not problem.tumors:
        raise InputError("tumors", "a design needs at least one tumour to place dwell groups for")
    try:
        load_source(block.source)
    except InputError as error:
        raise InputError("design.source", error.problem) from None
    extent = float(np.max(problem.implant.mesh.extents))
    if block.dwell_lengths[1] > extent:
        raise InputError(
            "design.dwell_length",
            f"{block.dwell_lengths[1]:g} mm is longer than the implant ({extent:.3g} mm)",
        )
    _check_organs_apart(problem)


def _check_organs_apart(problem: Problem) -> None:
    """Refuse an organ at risk that overlaps a tumour: no dose can cover the one and spare
    the other."""
    for i, organ in enumerate(organ_points(problem)):
        for k, tumour in enumerate(problem.tumors):
            if len(organ.points) and ray_contains(tumour.mesh, organ.points).any():
                raise InputError(
                    f"organs[{i}] ({organ.organ.name})",
                    f"overlaps tumors[{k}]: a tumour cannot be covered while its own volume is "
                    "spared",
                )
