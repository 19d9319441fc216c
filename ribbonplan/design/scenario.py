"""The designed scenario: the input with the placed ribbons and without its design block, an
ordinary ``ribbonplan/scenario-1`` scenario (FORMATS.md, "Design"). Lengths mm."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ribbonplan.geometry.ribbon import RibbonSpec
from ribbonplan.io.scenario import build_problem, mesh_folder
from ribbonplan.problem import Problem
from ribbonplan.schema import Scenario

#: What the designed scenario's name adds to the input's.
SUFFIX = "-design"


def ribbon_entry(spec: RibbonSpec) -> dict[str, Any]:
    """The scenario file's entry of one placed ribbon."""
    start = spec.start
    return {
        "name": spec.name,
        "channels": spec.channels,
        "start": {
            "position": [float(v) for v in start[:3, 3]],
            "tangent": [float(v) for v in start[:3, 0]],
            "binormal": [float(v) for v in start[:3, 2]],
        },
        "dwell_length": float(spec.dwell_length),
    }


def designed_document(problem: Problem, specs: Sequence[RibbonSpec]) -> dict[str, Any]:
    """The designed scenario as plain data: the input's fields but the design block, its name
    with :data:`SUFFIX`, and ``specs`` as its ribbons."""
    document = problem.scenario.model_dump(mode="json", exclude_none=True)
    document.pop("design", None)
    document["name"] = problem.name + SUFFIX
    document["ribbons"] = [ribbon_entry(spec) for spec in specs]
    return document


def designed_problem(problem: Problem, specs: Sequence[RibbonSpec]) -> Problem:
    """The designed scenario, validated and built like any scenario (mesh paths still those
    of the input's file)."""
    return build_problem(Scenario.model_validate(designed_document(problem, specs)), problem.source)


def without_ribbons(problem: Problem, names: set[str]) -> Problem:
    """``problem`` (a designed one) without the ribbons ``names``."""
    kept = [spec for spec in problem.ribbons if spec.name not in names]
    document = problem.scenario.model_dump(mode="json", exclude_none=True)
    document["ribbons"] = [ribbon_entry(spec) for spec in kept]
    return build_problem(Scenario.model_validate(document), problem.source)


def rebased(document: dict[str, Any], source: Path | None, folder: Path) -> dict[str, Any]:
    """``document`` with every mesh path, relative to the scenario file ``source``, made
    relative to ``folder`` (where the designed scenario is written)."""
    base = mesh_folder(source).resolve()
    target = Path(folder).resolve()

    def visit(value: Any) -> Any:
        if isinstance(value, dict):
            if set(value) == {"mesh"} and isinstance(value["mesh"], dict):
                mesh = dict(value["mesh"])
                mesh["path"] = os.path.relpath(base / mesh["path"], target)
                return {"mesh": mesh}
            return {key: visit(item) for key, item in value.items()}
        if isinstance(value, list):
            return [visit(item) for item in value]
        return value

    return visit(document)
