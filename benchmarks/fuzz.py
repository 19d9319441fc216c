"""Fuzz campaign: mutated scenarios and plans through every command, bounded in time.

Each input is a built-in scenario or a hand-built plan of one (no-obstacle, multi-ribbon,
implant-fig8), mutated as data and sometimes as bytes (:func:`ribbonplan.testing.mutate_data`,
:func:`~ribbonplan.testing.mutate_bytes`). A mutated scenario goes through ``inspect``,
``plan --stage rrt`` (300 iterations per ribbon), ``verify`` and ``coverage`` (with its
scenario's hand-built plan); a mutated plan through ``verify`` and ``coverage``, and every
``--heavy-every``-th one also through ``view``, ``export`` and ``dose``. Every fourth input is
one of the clinic's (:mod:`benchmarks.fuzz_clinic`): a mutated dwell file through ``dicom``
and ``view --dwells``, hostile option values for ``dose``, ``dicom``, ``export``, ``plan`` and
``import`` (of a DICOM study written once), a mutated along-away CSV through ``tg43``, or a
mutated scenario through ``baseline``. Every run
is made in-process (``ribbonplan.cli.main``) with a time bound; it is counted as

* ``ok``: exit 0 (or 3/4/5/6, a result: a plan that breaks a rule, a partial plan, thin walls
  or organ limits that cost coverage);
* ``clean``: exit 1 with exactly one line on stderr (or argparse's usage error, exit 2), and
  nothing written at the output path;
* ``crash``: any other exception, an exit 1 with other than one line, or an output written by
  a run that failed;
* ``hang``: the run passed ``--timeout`` seconds; or no input finished in
  :data:`STALL_RUNS` times that (a run stuck in native code, which the per-run timer cannot
  stop: a 10^6 mm sphere being meshed was one), and the campaign stops there.

Run from the repository root::

    .venv/bin/python -m benchmarks.fuzz [--inputs 10000] [--seed 0] [--workers 2]
        [--timeout 60] [--budget 3600]
"""

from __future__ import annotations

from benchmarks.one_core import command, machine  # first: one BLAS thread before numpy loads

# isort: split
import argparse
import contextlib
import io
import json
import logging
import multiprocessing
import os
import random
import shutil
import signal
import tempfile
import time
import traceback
from collections import Counter
from multiprocessing import Pool
from pathlib import Path

import yaml

from ribbonplan.cli import main as cli_main
from ribbonplan.cli.common import EXIT_USAGE
from ribbonplan.io.builtin import builtin_scenarios
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario, resolve_scenario_path
from ribbonplan.testing import implant_fig8_plan, mutated_file_bytes, plan_of, steps_to_entry

from .fuzz_clinic import clinic_runs, write_clinic_inputs

PLANNED = ("no-obstacle", "multi-ribbon", "implant-fig8")
#: Exit codes that are results, not errors.
RESULTS = {0, 3, 4, 5, 6}
#: Runs' timeouts without any input finishing after which the campaign counts a hang and
#: stops: a run stuck in native code, where the per-run timer cannot stop it.
STALL_RUNS = 10


class Hang(Exception):
    """A run passed its time bound."""


def _alarm(_signal, _frame) -> None:
    raise Hang


def _setup(folder: str) -> None:
    """Worker start: warnings silenced, the hand-built plans (and the clinic's inputs) written
    into ``folder``."""
    logging.basicConfig(stream=io.StringIO(), level=logging.ERROR)
    signal.signal(signal.SIGALRM, _alarm)
    _plans(folder)
    write_clinic_inputs(folder)


def _plans(folder: str) -> None:
    for name in PLANNED:
        path = Path(folder) / f"{name}.plan.json"
        if not path.exists():
            problem = load_scenario(name)
            if name == "implant-fig8":
                plan = implant_fig8_plan(problem)
            else:
                plan = plan_of(problem, [steps_to_entry(problem, s) for s in problem.ribbons])
            write_plan(plan, path)


def run_one(argv: list[str], out: Path | None, timeout: float) -> tuple[str, str]:
    """Run one command line in-process; its outcome (ok, clean, crash, hang) and a note."""
    err, sink = io.StringIO(), io.StringIO()
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(sink):
            code = cli_main(argv)
    except Hang:
        return "hang", shown(argv)
    except SystemExit as error:  # argparse's usage error: exit 2, the usage and one error line
        last = err.getvalue().strip().splitlines()[-1:] or [""]
        if error.code == EXIT_USAGE and "error:" in last[0] and not (out and out.exists()):
            return "clean", ""
        return "crash", f"{shown(argv)}: SystemExit {error.code}"
    except BaseException as error:  # every other exception is a crash
        last = traceback.format_exception_only(type(error), error)[-1].strip()
        return "crash", f"{shown(argv)}: {_cut(last)}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    lines = err.getvalue().strip().splitlines()
    wrote = out is not None and out.exists()
    if code in RESULTS:
        return "ok", ""
    if code == 1 and len(lines) == 1 and not wrote:
        return "clean", ""
    return "crash", f"{shown(argv)}: exit {code}, {len(lines)} lines, wrote {wrote}"


def shown(argv: list[str]) -> str:
    """The command line of a note, each argument as Python writes it (a control character
    visible) and cut to 80 characters."""
    return " ".join(_cut(arg if arg.isprintable() and arg else repr(arg)) for arg in argv)


def _cut(text: str, most: int = 80) -> str:
    return text if len(text) <= most else f"{text[: most - 14]}...({len(text)} chars)"


def fuzz_one(task: tuple[int, int, str, int, float]) -> list[tuple[str, str, str]]:
    """Mutate input ``index`` and run it through its commands; (command, outcome, note)."""
    seed, index, folder, heavy_every, timeout = task
    rng = random.Random(seed * 10**7 + index)
    work = Path(tempfile.mkdtemp(dir=folder))
    try:
        if index % 2 == 0:
            return _scenario_runs(rng, work, folder, timeout)
        if index % 4 == 3:
            return [
                (cmd, *run_one(argv, out, timeout))
                for cmd, argv, out in clinic_runs(rng, work, folder)
            ]
        return _plan_runs(rng, work, folder, timeout, heavy=index % (4 * heavy_every) == 1)
    except Exception as error:  # the harness's own failure: counted, never fatal
        return [("harness", "harness", f"input {index}: {type(error).__name__}: {error}")]
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _write(path: Path, data: object, rng: random.Random) -> None:
    path.write_bytes(mutated_file_bytes(data, path.suffix, rng))


def _scenario_runs(rng, work: Path, folder: str, timeout: float) -> list[tuple[str, str, str]]:
    name = rng.choice(builtin_scenarios())
    scenario = work / f"s{rng.choice(['.yaml', '.json'])}"
    _write(scenario, yaml.safe_load(resolve_scenario_path(name).read_text()), rng)
    s, out = str(scenario), work / "planned.json"
    runs = [
        ("inspect", ["inspect", s], None),
        (
            "plan",
            [
                "plan",
                s,
                "--out",
                str(out),
                "--stage",
                "rrt",
                "--max-iterations",
                "300",
                "--time-limit",
                "2",
                "-q",
            ],
            out,
        ),
    ]
    if name in PLANNED:
        plan = str(Path(folder) / f"{name}.plan.json")
        runs += [("verify", ["verify", s, plan], None), ("coverage", ["coverage", s, plan], None)]
    return [(cmd, *run_one(argv, target, timeout)) for cmd, argv, target in runs]


def _plan_runs(
    rng, work: Path, folder: str, timeout: float, heavy: bool
) -> list[tuple[str, str, str]]:
    name = rng.choices(PLANNED, weights=(5, 4, 1))[0]  # implant-fig8's mesh loads slowest
    base = json.loads((Path(folder) / f"{name}.plan.json").read_text())
    plan = work / "p.json"
    _write(plan, base, rng)
    p = str(plan)
    runs = [("verify", ["verify", name, p], None), ("coverage", ["coverage", name, p], None)]
    if heavy:
        html, out, dose = work / "v.html", work / "export", work / "dose"
        runs += [
            ("view", ["view", name, p, "--html", str(html)], html),
            ("export", ["export", name, p, "--out", str(out)], out),
            ("dose", ["dose", name, p, "--out", str(dose)], dose),
        ]
    return [(cmd, *run_one(argv, target, timeout)) for cmd, argv, target in runs]


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.fuzz", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--inputs", type=int, default=10000, help="mutated inputs (10000)")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (0)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per run (60)")
    parser.add_argument("--budget", type=float, default=3600.0, help="seconds in all (3600)")
    parser.add_argument(
        "--heavy-every",
        type=int,
        default=10,
        help="every N-th plan also goes through view, export and dose (10)",
    )
    args = parser.parse_args()
    print(f"machine: {machine()}")
    print(f"command: {command('benchmarks.fuzz')}")
    started = time.perf_counter()
    folder = tempfile.mkdtemp(prefix="ribbonplan-fuzz-")
    counts: Counter = Counter()
    inputs, notes = 0, []
    tasks = [(args.seed, i, folder, args.heavy_every, args.timeout) for i in range(args.inputs)]
    stall = STALL_RUNS * args.timeout
    try:
        with Pool(args.workers, initializer=_setup, initargs=(folder,)) as pool:
            results = pool.imap_unordered(fuzz_one, tasks)
            while time.perf_counter() - started <= args.budget:
                try:
                    runs = results.next(timeout=stall)
                except StopIteration:
                    break
                except multiprocessing.TimeoutError:  # a run stuck in native code
                    counts["(unknown)", "hang"] += 1
                    notes.append(f"hang: no input finished in {stall:g} s; campaign stopped")
                    break
                inputs += 1
                _count(runs, counts, notes)
                if inputs % 500 == 0:
                    print(f"{inputs} inputs: {_totals(counts)}", flush=True)
            pool.terminate()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    _report(inputs, counts, notes, time.perf_counter() - started)


def _count(runs: list[tuple[str, str, str]], counts: Counter, notes: list[str]) -> None:
    """Count one input's runs (command, outcome, note), keeping the first notes of each
    outcome."""
    for cmd, outcome, note in runs:
        counts[cmd, outcome] += 1
        kept = [n for n in notes if n.startswith(outcome)]
        if note and len(kept) < (5 if outcome == "harness" else 20):
            notes.append(f"{outcome}: {note}")


def _totals(counts: Counter) -> dict[str, int]:
    """Runs per outcome, over every command (the harness's own failures apart)."""
    outcomes = ("ok", "clean", "crash", "hang", "harness")
    return {o: sum(n for (_, outcome), n in counts.items() if outcome == o) for o in outcomes}


def _report(inputs: int, counts: Counter, notes: list[str], seconds: float) -> None:
    outcomes = ("ok", "clean", "crash", "hang")
    print(f"{inputs} inputs tried in {seconds:.0f} s")
    print(f"{'command':10}" + "".join(f"{o:>8}" for o in outcomes))
    for cmd in sorted({cmd for cmd, _ in counts}):
        print(f"{cmd:10}" + "".join(f"{counts[cmd, o]:>8}" for o in outcomes))
    totals = _totals(counts)
    print(f"{'all runs':10}" + "".join(f"{totals[o]:>8}" for o in outcomes))
    print(f"harness failures (not ribbonplan's): {totals['harness']}")
    for note in notes:
        print(note)
    runs = sum(n for o, n in totals.items() if o != "harness")
    print(json.dumps({"inputs": inputs, "runs": runs, **totals}))


if __name__ == "__main__":
    os.environ.setdefault("COLUMNS", "120")
    main()
