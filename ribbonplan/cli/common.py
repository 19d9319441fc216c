"""What several commands share: exit codes, the SCENARIO/PLAN arguments, reading a plan that
belongs to the scenario, every input of a command and the check of its output paths against
them, number options, the planners' console and progress display, and writing a plan with its
summary."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from ribbonplan.errors import (
    InputError,
    LimitsMissedError,
    PlanFormatError,
    RibbonplanError,
    WorkLimitError,
)

if TYPE_CHECKING:
    from rich.console import Console

    from ribbonplan.evaluation.dose import DoseResult
    from ribbonplan.plans import Plan
    from ribbonplan.problem import Problem

EXIT_OK, EXIT_BAD_INPUT, EXIT_USAGE, EXIT_INVALID_PLAN, EXIT_NOT_SOLVED = 0, 1, 2, 3, 4
EXIT_NOT_PRINTABLE = 5
EXIT_LIMITS_MISSED = 6


#: A whole number as an option writes it.
INTEGER = re.compile(r"[+-]?\d+", re.ASCII)

#: Width of the output when it goes to a file or a pipe: wide enough that no table is cut.
PIPED_WIDTH = 1000


#: The option of every library parameter an error may name: its field
#: (:attr:`ribbonplan.errors.InputError.field`) or, for a name with an underscore, its words.
#: Each command's ``FLAGS`` (:func:`flags_of`) holds those of its own options.
PARAMETER_FLAGS = {
    "air_kerma": "--air-kerma",
    "allow_missed_limits": "--allow-missed-limits",
    "allow_thin_walls": "--allow-thin-walls",
    "calibration_date": "--calibration-date",
    "dwells": "--dwells",
    "entry": "--entry",
    "implant": "--implant",
    "lumen": "--lumen",
    "machine": "--machine",
    "material_hu": "--material-hu",
    "min_dwell_time": "--min-dwell-time",
    "min_v100": "--min-v100",
    "name": "--name",
    "obstacles": "--obstacle",
    "organs": "--organ",
    "patient_id": "--patient-id",
    "patient_name": "--patient-name",
    "prescription": "--prescription",
    "scheduler": "--scheduler",
    "soft_organs": "--soft-organs",
    "source": "--source",
    "source_date": "--source-date",
    "starts": "--starts",
    "step": "--step",
    "tip_offset": "--tip-offset",
    "transfer_tube": "--transfer-tube",
    "treatment_date": "--treatment-date",
    "tumours": "--tumour",
    "voxel": "--voxel",
    "workers": "--workers",
}


#: The option that sets each work limit of :class:`ribbonplan.limits.WorkLimits`.
WORK_LIMIT_FLAGS = {
    "sweep_samples": "--max-sweep-samples",
    "grid_points": "--max-grid-points",
    "dwells": "--max-dwells",
    "dose_pairs": "--max-dose-pairs",
    "lp_entries": "--max-lp-entries",
    "starts": "--max-starts",
    "tg43_points": "--max-tg43-points",
    "mesh_triangles": "--max-mesh-triangles",
}


def with_options(text: str, flags: dict[str, str]) -> str:
    """A library's message ``text`` in the command line's words: every parameter of
    ``flags`` with an underscore in its name named by its option, and a work limit (``the
    work limit grid_points``) by its option."""
    for name, flag in WORK_LIMIT_FLAGS.items():
        text = text.replace(f"the work limit {name}", f"the limit with {flag} N")
    for name, flag in flags.items():
        if "_" in name:
            text = re.sub(rf"(?<![\w.]){re.escape(name)}(?!\w)", flag, text)
    return text


def number(text: str) -> float:
    """An option's number (argparse's ``type``): a finite one must be written as
    :data:`ribbonplan.checks.DECIMAL` says, so ``1_0`` or Arabic-Indic digits are refused
    rather than read as Python reads them; ``nan`` and ``inf`` go on to the library's check,
    which names the parameter (exit 1)."""
    from ribbonplan.checks import DECIMAL  # numpy: not at --help

    value = float(text)
    if math.isfinite(value) and DECIMAL.fullmatch(text.strip()) is None:
        raise argparse.ArgumentTypeError(
            f"not a number: {text!r} (digits, a sign, a point and an exponent only)"
        )
    return value


def integer(text: str) -> int:
    """An option's whole number: ASCII digits with an optional sign (argparse's ``type``;
    ``1_0`` is refused, not read as 10)."""
    value = int(text)
    if INTEGER.fullmatch(text.strip()) is None:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r} (digits and a sign only)")
    return value


def flags_of(*names: str) -> dict[str, str]:
    """The options of the parameters ``names`` (:data:`PARAMETER_FLAGS`), a command's
    ``FLAGS``."""
    return {name: PARAMETER_FLAGS[name] for name in names}


def stdout_console() -> Console:
    """A rich console on stdout: the terminal's width on a terminal, else
    :data:`PIPED_WIDTH`, so that tables printed to a file or a pipe are whole."""
    from rich.console import Console

    return Console(width=None if sys.stdout.isatty() else PIPED_WIDTH)


def scenario_arguments(parser: argparse.ArgumentParser, plan_file: bool = False) -> None:
    """SCENARIO (and, with ``plan_file``, PLAN after it) and ``--channels``."""
    parser.add_argument(
        "scenario", metavar="SCENARIO", help="scenario file (YAML/JSON) or built-in name"
    )
    if plan_file:
        parser.add_argument("plan", metavar="PLAN", help="plan file (ribbonplan/plan-1 JSON)")
    parser.add_argument(
        "--channels", type=integer, metavar="N", help="replace every ribbon's channel count by N"
    )


def quiet_argument(parser: argparse.ArgumentParser) -> None:
    """``-q``/``--quiet``."""
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="no progress display and no summary table"
    )


def load_problem(args: argparse.Namespace, design: bool = False) -> Problem:
    """The scenario of ``args.scenario`` with ``args.channels`` applied (if the command has
    it); a scenario with no ribbons (a design block) only for ``design``.

    Raises:
        InputError: naming ``ribbons``, for a design scenario where ribbons are needed.
    """
    from ribbonplan.io.scenario import load_scenario

    problem = load_scenario(args.scenario, channels=getattr(args, "channels", None))
    if not problem.ribbons and not design:
        raise InputError(
            "ribbons",
            "the scenario has none, only a design block: ribbonplan design places them",
            None if problem.source is None else str(problem.source),
        )
    return problem


def load_plan(args: argparse.Namespace, problem: Problem, ribbons: bool = True) -> Plan:
    """The plan of ``args.plan``, read through the guarded path and checked against the
    scenario: its ``scenario`` name and, with ``ribbons``, its ribbons those of the scenario,
    once each, with its channels, width, thickness and dwell length (rule 0 of ``verify``).
    Commands that verify the plan (``verify``, ``export``) pass ``ribbons=False``: the
    verifier reports rule 0 with the other rules (exit 3); for the others a plan whose
    ribbons are not the scenario's is bad input (exit 1).

    Raises:
        PlanFormatError: naming the plan file, the field and the problem.
    """
    from ribbonplan.io.plan import check_plan_scenario, read_plan
    from ribbonplan.verifier import scenario_violations

    plan = read_plan(args.plan)
    try:
        check_plan_scenario(plan, problem.name)
        names = [ribbon.name for ribbon in plan.ribbons]
        violations = scenario_violations(problem, plan) if ribbons else []
        if violations:
            violation = violations[0]
            index = names.index(violation.ribbon) if violation.ribbon in names else None
            field = "ribbons" if index is None else f"ribbons[{index}] ({violation.ribbon})"
            problem_text = violation.message
            if index is None and violation.ribbon:
                problem_text = f"{violation.ribbon}: {problem_text}"
            raise PlanFormatError(field, f"{problem_text} (the plan is not of this scenario)")
    except PlanFormatError as error:
        raise error.in_file(args.plan) from None
    return plan


@contextmanager
def naming_file(path: Path | str | None):
    """Inside the block, a :class:`WorkLimitError` (the input at ``path`` asks for too much
    work) names the file ``path`` (a built-in scenario's, if that is where it came from)."""
    try:
        yield
    except WorkLimitError as error:
        raise (error if path is None else error.in_file(path)) from None


def naming_plan(args: argparse.Namespace):
    """:func:`naming_file` of the plan file ``args.plan``."""
    return naming_file(args.plan)


#: The arguments (``args`` attributes) of the commands that name a file or folder the command
#: reads, besides SCENARIO (whose meshes :func:`command_inputs` adds): every one is an input
#: that no output may write over or remove.
INPUT_ARGUMENTS = ("plan", "dwells", "along_away", "dicom_dir")


def command_inputs(args: argparse.Namespace, problem: Problem | None = None) -> list[Path]:
    """Every file the command of ``args`` reads: the scenario file of ``problem`` and every
    mesh it names, and each argument of :data:`INPUT_ARGUMENTS` that is given."""
    from ribbonplan.io.scenario import scenario_files

    inputs = [] if problem is None else list(scenario_files(problem))
    given = (getattr(args, name, None) for name in INPUT_ARGUMENTS)
    return inputs + [Path(value) for value in given if value is not None]


def check_output(
    args: argparse.Namespace,
    problem: Problem | None,
    target: str | Path,
    option: str = "--out",
    *,
    folder: bool = False,
    writes: Iterable[str] = (),
) -> Path:
    """Check an output path of a command before any work (every command that writes calls
    this): not one of the command's inputs (:func:`command_inputs`), no input inside a folder
    entry it replaces, a file where a file is written and a folder where a folder is, in a
    writable place. ``folder``: ``target`` is a folder of outputs, ``writes`` the names of its
    entries (a trailing ``/`` for a folder). See
    :func:`ribbonplan.io.files.check_output_path`.

    Raises:
        OutputError: naming ``option`` and the problem.
    """
    from ribbonplan.io.files import check_output_path

    inputs = command_inputs(args, problem)
    return check_output_path(target, option, folder=folder, inputs=inputs, writes=writes)


def exit_code_of(error: RibbonplanError) -> int:
    """The exit code of a command that stopped on ``error``: 6 for organ limits missed
    (:class:`~ribbonplan.errors.LimitsMissedError`), else 1."""
    return EXIT_LIMITS_MISSED if isinstance(error, LimitsMissedError) else EXIT_BAD_INPUT


def warn_if_missed(result: DoseResult, flags: dict[str, str]) -> None:
    """A warning on stderr, in the words of ``flags``, when the organ limits left ``result``'s
    V100 below the least asked for (written with ``--allow-missed-limits``)."""
    from ribbonplan.evaluation.dose import check_limits_met

    text = check_limits_met(result, allowed=True)
    if text is not None:
        print(f"ribbonplan: warning: {with_options(text, flags)}", file=sys.stderr, flush=True)


def warn_if_not_printable(problem: Problem, console: Console) -> None:
    """One line per wall the scenario's geometry makes thinner than its printing profile's
    ``min_wall`` (:func:`ribbonplan.printing.printability_problems`)."""
    from ribbonplan.printing import printability_problems

    for problem_line in printability_problems(problem.scenario):
        console.print(
            f"warning: not printable: {problem_line}", markup=False, highlight=False, soft_wrap=True
        )


def planner_console(args: argparse.Namespace) -> tuple[Console, bool]:
    """The stderr console of a planning command (silent with ``-q``) and whether it shows
    live progress (only on a terminal)."""
    from rich.console import Console

    console = Console(stderr=True, quiet=args.quiet)
    return console, not args.quiet and console.is_terminal


@contextmanager
def planner_progress(console: Console, enabled: bool):
    """The pipeline's callbacks ``(progress, on_stage)``: one rich progress line per ribbon
    during the RRT and a line naming the stage; ``(None, None)`` when not ``enabled``."""
    if not enabled:
        yield None, None
        return
    from rich.progress import Progress, SpinnerColumn, TaskID, TextColumn, TimeElapsedColumn

    columns = (
        TextColumn("{task.description}"),
        SpinnerColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=True) as bar:
        tasks: dict[str, TaskID] = {}

        def update(name: str, iteration: int, tree_size: int) -> None:
            if name not in tasks:
                tasks[name] = bar.add_task(f"ribbon {name}", info="")
            bar.update(tasks[name], info=f"{iteration} iterations, {tree_size} nodes")

        def on_stage(stage: str) -> None:
            if stage == "sqp":
                bar.add_task("optimizing", info="")

        yield update, on_stage


def write_and_summarise(plan: Plan, path: Path | str, console: Console) -> None:
    """Write ``plan`` atomically to ``path`` and print its summary table."""
    from ribbonplan.io.plan import write_plan

    from .report import print_plan_summary

    write_plan(plan, path)
    print_plan_summary(plan, console)
