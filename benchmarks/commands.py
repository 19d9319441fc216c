"""Benchmark: the commands a user times, as whole processes on one pinned core.

On the demo scenario (implant-fig8) and its plan, as ``make demo`` runs them: ``inspect``,
``plan`` (seed 0), ``dose`` of that plan and ``dicom --dwells`` of its dwell file; then
``plan`` of implant-fig8 at ``limits.max_step`` 1 mm against 2 mm (the scenario's), whose
ratio says how the planner scales with the resolution. Each is the median of ``--repeats``
fresh processes (``python -m ribbonplan.cli``) pinned to one core with one BLAS thread, with
the largest resident memory of the runs. Every plan is verified afterwards by ``ribbonplan
verify`` (not timed) and its objective and SQP iterations recorded, so that a faster planner
can be compared with an earlier one on the plans it makes. Raw results go to
``docs/results/commands.json``; times s, memory MiB, objectives rad^2. Run from the
repository root::

    .venv/bin/python -m benchmarks.commands [--repeats 3] [--out docs/results/commands.json]
"""

from __future__ import annotations

from benchmarks.one_core import command, machine, pin_one_core, timed_process  # first

# isort: split
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

from ribbonplan.io.scenario import resolve_scenario_path

#: The demo scenario.
SCENARIO = "implant-fig8"
#: The goals of issue 26 (s; the last a ratio), by case.
GOALS = {"inspect": 0.4, "plan": 1.5, "dose": 2.0, "dicom": 3.0, "plan 1 mm / 2 mm": 2.0}


def fine_scenario(folder: Path) -> Path:
    """implant-fig8 with ``limits.max_step`` 1 mm, written to ``folder``."""
    document = yaml.safe_load(resolve_scenario_path(SCENARIO).read_text())
    document["limits"]["max_step"] = 1.0
    document["name"] = f"{SCENARIO}-1mm"
    path = folder / f"{SCENARIO}-1mm.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def plan_figures(scenario: str | Path, plan: Path) -> dict[str, Any]:
    """The plan's status, SQP objective (rad^2) and iterations, and whether ``ribbonplan
    verify`` passes it."""
    document = json.loads(plan.read_text())
    sqp = document["stages"].get("sqp", {})
    verify = [sys.executable, "-m", "ribbonplan.cli", "verify", str(scenario), str(plan)]
    verified = subprocess.run(verify, capture_output=True, check=False).returncode == 0
    return {
        "status": document["status"],
        "objective": sqp.get("objective"),
        "iterations": sqp.get("iterations"),
        "verified": verified,
    }


def measure(folder: Path, repeats: int) -> list[dict[str, Any]]:
    """Every case of the module docstring, timed: name, command, timing and figures."""
    plan, fine = folder / "plan.json", fine_scenario(folder)
    dwells = folder / "dose-0" / "dwells.json"
    cases = {
        "inspect": lambda k: ["inspect", SCENARIO],
        "plan": lambda k: ["plan", SCENARIO, "--out", str(plan)],
        "dose": lambda k: ["dose", SCENARIO, str(plan), "--out", str(folder / f"dose-{k}")],
        "dicom": lambda k: [
            "dicom",
            SCENARIO,
            str(plan),
            "--out",
            str(folder / f"dicom-{k}"),
            "--dwells",
            str(dwells),
        ],
        "plan 1 mm": lambda k: ["plan", str(fine), "--out", str(folder / "plan-1mm.json")],
    }
    found = []
    for name, arguments in cases.items():
        record = {"case": name, "command": ["ribbonplan", *arguments(0)]}
        record |= timed_process(arguments, repeats)
        if name.startswith("plan"):
            scenario = fine if name == "plan 1 mm" else SCENARIO
            record |= plan_figures(scenario, Path(arguments(0)[3]))
        found.append(record)
        print(f"{name}: {record['seconds']:.2f} s, {record['memory_mib']:.0f} MiB", flush=True)
    return found


def table(cases: list[dict[str, Any]]) -> str:
    """The markdown table of the cases against their goals."""
    by_name = {case["case"]: case for case in cases}
    ratio = by_name["plan 1 mm"]["seconds"] / by_name["plan"]["seconds"]
    rows = ["| case | median s | MiB | goal | met |", "|---|---|---|---|---|"]
    for name in ("inspect", "plan", "dose", "dicom"):
        case, goal = by_name[name], GOALS[name]
        met = "yes" if case["seconds"] <= goal else "no"
        rows.append(
            f"| {name} | {case['seconds']:.2f} | {case['memory_mib']:.0f} | <= {goal:g} s | {met} |"
        )
    goal = GOALS["plan 1 mm / 2 mm"]
    rows.append(
        f"| plan 1 mm / 2 mm | {ratio:.2f}x | | <= {goal:g}x | {'yes' if ratio <= goal else 'no'} |"
    )
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each case (median)")
    parser.add_argument("--out", default="docs/results/commands.json", help="raw results")
    args = parser.parse_args()
    pinned = pin_one_core()
    print(f"{machine()} ({pinned}); `{command('benchmarks.commands')}`\n", flush=True)
    with tempfile.TemporaryDirectory() as folder:
        cases = measure(Path(folder), args.repeats)
    document = {
        "machine": machine(),
        "pinned": pinned,
        "repeats": args.repeats,
        "goals": GOALS,
        "cases": cases,
    }
    Path(args.out).write_text(json.dumps(document, indent=1) + "\n")
    print(f"\n{table(cases)}\n\nraw results: {args.out}")


if __name__ == "__main__":
    main()
