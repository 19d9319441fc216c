"""Benchmark: the commands a user times, as whole processes on one pinned core.

On the demo scenario (implant-fig8) and its plan, as ``make demo`` runs them: ``inspect``,
``plan`` (seed 0), ``dose`` of that plan and ``dicom --dwells`` of its dwell file; then
``plan`` of implant-fig8 at ``limits.max_step`` 1 mm against 2 mm (the scenario's), whose
ratio says how the planner scales with the resolution. Each is the median of ``--repeats``
fresh processes (``python -m ribbonplan.cli``) pinned to one core with one BLAS thread, with
the largest resident memory of the runs. Every plan is verified afterwards by ``ribbonplan
verify`` (not timed) and its objective and SQP iterations recorded, so that a faster planner
can be compared with an earlier one on the plans it makes. With ``--base REV``, a detached
git worktree of that revision is timed too, each of its runs right after one of this tree's
(with its own outputs and its own plans), so that a shared machine's drift over the minutes of
a run falls on both alike. Beside each case goes its floor: a fresh process that imports
what the command imports (found by python's ``-X importtime``) and does nothing else, with
ribbonplan's modules and without them. Raw results go to ``docs/results/commands.json``;
times s, memory MiB, objectives rad^2. Run from the repository root::

    .venv/bin/python -m benchmarks.commands [--repeats 3] [--base REV] [--out FILE.json]
"""

from __future__ import annotations

from benchmarks.one_core import (  # first
    command,
    environment_of,
    machine,
    pin_one_core,
    timed_process,
    timed_python,
)

# isort: split
import argparse
import contextlib
import json
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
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


def case_commands(folder: Path, fine: Path) -> dict[str, Callable[[int], list[str]]]:
    """The arguments of run ``k`` of every case, its outputs written into ``folder``
    (``fine``: the 1 mm scenario)."""
    plan, dwells = folder / "plan.json", folder / "dose-0" / "dwells.json"
    return {
        "inspect": lambda k: ["inspect", SCENARIO],
        "plan": lambda k: ["plan", SCENARIO, "--out", str(plan)],
        "dose": lambda k: ["dose", SCENARIO, str(plan), "--out", str(folder / f"dose-{k}")],
        "dicom": lambda k: [
            *("dicom", SCENARIO, str(plan), "--out", str(folder / f"dicom-{k}")),
            *("--dwells", str(dwells)),
        ],
        "plan 1 mm": lambda k: ["plan", str(fine), "--out", str(folder / "plan-1mm.json")],
    }


def measure(folder: Path, repeats: int, base: Path | None = None) -> list[dict[str, Any]]:
    """Every case of the module docstring, timed: name, command, timing and figures. With
    ``base`` (the root of another checkout), every run of this tree is followed by one of
    ``base``'s, into its own folder, and its timing and figures go under ``"base"``."""
    fine = fine_scenario(folder)
    trees = {"now": None} | ({"base": base} if base is not None else {})
    commands = {}
    for name in trees:
        (folder / name).mkdir()
        commands[name] = case_commands(folder / name, fine)
    found = []
    for case, arguments in commands["now"].items():
        record: dict[str, Any] = {"case": case, "command": ["ribbonplan", *arguments(0)]}
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
        for k in range(repeats):
            for name, tree in trees.items():
                run = commands[name][case]
                runs[name].append(timed_process(lambda _, run=run, k=k: run(k), 1, tree))
        for name in trees:
            timing = merged(runs[name])
            if case.startswith("plan"):
                scenario = fine if case == "plan 1 mm" else SCENARIO
                timing |= plan_figures(scenario, Path(commands[name][case](0)[3]))
            record |= timing if name == "now" else {"base": timing}
        record["imports"] = import_floor(commands["now"][case](repeats), repeats)
        found.append(record)
        then = f" (base {record['base']['seconds']:.2f} s)" if base is not None else ""
        floor = record["imports"]["seconds"]
        print(
            f"{case}: {record['seconds']:.2f} s{then}, {record['memory_mib']:.0f} MiB, "
            f"its imports alone {floor:.2f} s",
            flush=True,
        )
    return found


def import_floor(arguments: Sequence[str], repeats: int) -> dict[str, Any]:
    """How long a fresh process takes (median of ``repeats``, s) to import what the command
    ``ribbonplan <arguments>`` imports and do nothing else: every module (``"seconds"``), and
    only the libraries, every module but ribbonplan's own (``"libraries_seconds"``), with
    the libraries' names. No command can be faster than its ``"seconds"``."""
    ours, libraries = imported_modules(arguments)
    every = timed_python(lambda _: ["-c", "import " + ", ".join(ours + libraries)], repeats)
    alone = timed_python(lambda _: ["-c", "import " + ", ".join(libraries)], repeats)
    return {
        "seconds": every["seconds"],
        "runs": every["runs"],
        "libraries_seconds": alone["seconds"],
        "libraries_runs": alone["runs"],
        "libraries": libraries,
    }


def imported_modules(arguments: Sequence[str]) -> tuple[list[str], list[str]]:
    """The modules one run of ``ribbonplan <arguments>`` imports, from python's ``-X
    importtime`` report: ribbonplan's own that no other module imported, and the others that
    the process or one of ribbonplan's modules imported (each with what it imports)."""
    run = [sys.executable, "-X", "importtime", "-m", "ribbonplan.cli", *arguments]
    report = subprocess.run(
        run, capture_output=True, text=True, check=True, env=environment_of(None)
    ).stderr
    pending: dict[int, list[str]] = {}
    imported_by: list[tuple[str, str]] = []  # importtime prints the imported before the importer
    for line in report.splitlines():
        if not line.startswith("import time:") or "[us]" in line:
            continue
        label = line.rsplit("|", 1)[1]
        depth, name = (len(label) - len(label.lstrip()) - 1) // 2, label.strip()
        imported_by += [(name, child) for child in pending.pop(depth + 1, [])]
        pending.setdefault(depth, []).append(name)
    top = [name for name in pending.get(0, []) if not name.endswith("__main__")]
    ours = [name for name in top if _ours(name)]
    libraries = [name for name in top if not _ours(name)]
    libraries += [child for parent, child in imported_by if _ours(parent) and not _ours(child)]
    return ours, list(dict.fromkeys(libraries))


def _ours(module: str) -> bool:
    return module == "ribbonplan" or module.startswith("ribbonplan.")


def merged(timings: list[dict[str, Any]]) -> dict[str, Any]:
    """One timing of several of :func:`~benchmarks.one_core.timed_process`'s: the median of
    all their runs (s), the runs and the largest memory (MiB)."""
    runs = [seconds for timing in timings for seconds in timing["runs"]]
    memory = max(timing["memory_mib"] for timing in timings)
    return {"seconds": statistics.median(runs), "runs": runs, "memory_mib": memory}


def table(cases: list[dict[str, Any]]) -> str:
    """The markdown table of the cases against their goals, with the time of importing what
    each imports (and the base's times, when measured)."""
    by_name = {case["case"]: case for case in cases}
    based = "base" in cases[0]
    rows = [
        "| case |" + (" base s |" if based else "") + " median s | MiB | imports s | libraries s "
        "| goal | met |",
        "|---|" + ("---|" if based else "") + "---|---|---|---|---|---|",
    ]
    for name in ("inspect", "plan", "dose", "dicom"):
        case, goal = by_name[name], GOALS[name]
        then = f" {case['base']['seconds']:.2f} |" if based else ""
        met = "yes" if case["seconds"] <= goal else "no"
        floor = case["imports"]
        rows.append(
            f"| {name} |{then} {case['seconds']:.2f} | {case['memory_mib']:.0f} "
            f"| {floor['seconds']:.2f} | {floor['libraries_seconds']:.2f} | <= {goal:g} s "
            f"| {met} |"
        )
    ratio, goal = _ratio(by_name), GOALS["plan 1 mm / 2 mm"]
    then = f" {_ratio(by_name, 'base'):.2f}x |" if based else ""
    met = "yes" if ratio <= goal else "no"
    rows.append(f"| plan 1 mm / 2 mm |{then} {ratio:.2f}x | | | | <= {goal:g}x | {met} |")
    return "\n".join(rows)


def _ratio(by_name: dict[str, dict[str, Any]], tree: str | None = None) -> float:
    """plan at 1 mm over plan at 2 mm, of this tree or of the ``base``."""
    fine, coarse = by_name["plan 1 mm"], by_name["plan"]
    if tree is not None:
        fine, coarse = fine[tree], coarse[tree]
    return fine["seconds"] / coarse["seconds"]


@contextlib.contextmanager
def checkout(revision: str | None, folder: Path) -> Iterator[Path | None]:
    """A detached worktree of this repository at ``revision`` in ``folder`` (removed after),
    or None without a revision."""
    if revision is None:
        yield None
        return
    tree = folder / "base-tree"
    git = ["git", "worktree"]
    subprocess.run([*git, "add", "--detach", "-q", str(tree), revision], check=True)
    try:
        yield tree
    finally:
        subprocess.run([*git, "remove", "--force", str(tree)], check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each case (median)")
    parser.add_argument("--out", default="docs/results/commands.json", help="raw results")
    parser.add_argument(
        "--base",
        metavar="REV",
        help="also time this git revision, each of its runs right after one of this tree's",
    )
    args = parser.parse_args()
    pinned = pin_one_core()
    print(f"{machine()} ({pinned}); `{command('benchmarks.commands')}`\n", flush=True)
    with tempfile.TemporaryDirectory() as folder, checkout(args.base, Path(folder)) as base:
        cases = measure(Path(folder), args.repeats, base)
        commit = _commit(args.base) if args.base else None
    document = {
        "machine": machine(),
        "pinned": pinned,
        "repeats": args.repeats,
        "goals": GOALS,
        "commit": _commit("HEAD"),
        "base": commit,
        "cases": cases,
    }
    Path(args.out).write_text(json.dumps(document, indent=1) + "\n")
    print(f"\n{table(cases)}\n\nraw results: {args.out}")


def _commit(revision: str) -> str:
    """The commit (hex) of a git revision of this repository."""
    result = subprocess.run(["git", "rev-parse", revision], capture_output=True, text=True)
    return result.stdout.strip()


if __name__ == "__main__":
    main()
