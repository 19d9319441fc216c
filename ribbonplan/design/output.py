"""The folder ``ribbonplan design`` writes, all or nothing (FORMATS.md, "Design"):
``<name>-design.yaml`` (the designed scenario, mesh paths relative to the folder),
``<name>-design.plan.json`` (its verified plan), ``dose/`` (its dose, as ``ribbonplan dose``
writes it) and ``design.json`` (the candidates tried, the groups chosen and why)."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from ribbonplan.exporters.dose_folder import write_dose_folder
from ribbonplan.io.files import file_stem, staged_directory
from ribbonplan.io.plan import write_plan
from ribbonplan.problem import Problem

from . import DesignResult
from .scenario import designed_document, rebased

#: The report's file name.
REPORT = "design.json"
#: The dose folder's name.
DOSE = "dose"


def output_names(name: str) -> tuple[str, ...]:
    """The entries the design of scenario ``name`` writes into its folder (the name as
    :func:`~ribbonplan.io.files.file_stem` makes it a file name)."""
    stem = file_stem(name)
    return (f"{stem}-design.yaml", f"{stem}-design.plan.json", f"{DOSE}/", REPORT)


def write_design(source: Problem, result: DesignResult, out_dir: Path | str) -> list[Path]:
    """Write the design of ``source`` (the input scenario) into ``out_dir`` (staged: all or
    nothing); the paths written."""
    out_dir = Path(out_dir)
    names = output_names(source.name)
    document = rebased(designed_document(source, result.problem.ribbons), source.source, out_dir)
    dose = result.dose
    with staged_directory(out_dir) as staging:
        text = yaml.safe_dump(document, sort_keys=False, default_flow_style=None)
        (staging / names[0]).write_text(text, encoding="utf-8")
        write_plan(result.plan, staging / names[1])
        write_dose_folder(
            result.problem,
            result.plan,
            dose.dwells,
            dose.to_dict(),
            dose.dvh_samples(),
            staging / DOSE,
        )
        (staging / REPORT).write_text(json.dumps(result.report, indent=1) + "\n", "utf-8")
    return [out_dir / name.rstrip("/") for name in names]
