"""The single-channel baselines of Garg et al. (paper Sec. VII-A, Fig. 9; coverage in VII-B).

Every channel of every ribbon becomes its own one-channel ribbon, ``<ribbon>.<k>``, with the
ribbon's orientation and dwell length, planned by the sequential RRT one after another in a
chosen order (farthest from the entry region first, or nearest first), each solved one an
obstacle for the rest, in one attempt. Two methods (:data:`BASELINE_METHODS`):

* ``ribbonplan`` (the strongest single-channel baseline: our planner on single channels):
  each dwell segment sits where channel ``k`` of the ribbon's sits (start position moved by
  the channel's offset along the binormal), with the ribbon's thickness and a channel width
  of the pitch less the clearance and :data:`SINGLE_CHANNEL_MARGIN`, so that neighbouring
  dwell segments keep the clearance between them and the RRT room to leave its start
  (``margin=0`` leaves exactly the clearance); planned with ribbonplan's RRT settings.
* ``garg`` (Garg et al. as the paper ran them): round channels of the full channel width
  ``w = max(pitch, printing lumen)`` (never narrower than the lumen export cuts), modelled as
  a ``w x w`` cross-section; the dwell segments of a group are spaced ``w + clearance +
  margin`` apart along the binormal, centred on the group's pose (the margin,
  :data:`SINGLE_CHANNEL_MARGIN` by default, because the RRT keeps a safety margin of its own
  and could not leave a start exactly the clearance from its neighbour); curvature-only
  kinematics (torsion free, :func:`garg_limits`) and plain Algorithm 1
  (:func:`garg_settings`). When that spacing puts a dwell segment outside the implant or
  into another, the derived scenario does not load (:class:`~ribbonplan.errors.ScenarioError`):
  the group does not fit.

The derived scenario is an ordinary scenario file, so ``verify`` and ``coverage`` work on it
and its plan unchanged; for ``ribbonplan`` its dwell points are the original ribbons'.

Library use, as the ``ribbonplan baseline SCENARIO --out DIR`` command does it::

    problem = load_scenario("implant-fig8")
    run = run_baseline(problem, out_dir, order="farthest", seed=0, method="garg")  # writes nothing
    plan = mark_failed(run.problem, run.plan)  # verified
    write_baseline(run, plan)            # DIR/<name>-garg.yaml and .json, all or nothing

or step by step: :func:`derive_single_channel` (the scenario document),
:func:`write_single_channel_scenario` (``DIR/<name>-single.yaml``), ``load_scenario`` on it,
:func:`plan_baseline`. Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ribbonplan.geometry.ribbon import RibbonSpec
from ribbonplan.io.files import file_stem, staged_directory, write_atomically
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario_text, mesh_folder
from ribbonplan.planning.rrt import Progress, RRTResult, RRTSettings, plan_rrt
from ribbonplan.plans import Plan
from ribbonplan.problem import Problem
from ribbonplan.schema import Limits
from ribbonplan.tolerances import SINGLE_CHANNEL_MARGIN, single_channel_gap

__all__ = [
    "BASELINE_METHODS",
    "BASELINE_ORDERS",
    "BASELINE_TIME_LIMIT",
    "BaselinePlan",
    "BaselineRun",
    "baseline_paths",
    "derive_single_channel",
    "garg_limits",
    "garg_settings",
    "plan_baseline",
    "run_baseline",
    "single_channel_text",
    "write_baseline",
    "write_single_channel_scenario",
]

#: The baselines: ribbonplan's planner on single channels, and Garg et al.'s as the paper ran it.
BASELINE_METHODS = ("ribbonplan", "garg")
#: Suffix of the derived scenario's name and files, per method.
SUFFIXES = {"ribbonplan": "-single", "garg": "-garg"}
#: Twist (rad) a ``garg`` step may make: a quarter turn, so that with a curvature of either
#: sign every bending plane is reachable within one step (a round tube bends in any plane).
GARG_STEP_TWIST = math.pi / 2
#: Total torsion (rad) of a ``garg`` channel: never binding, since a plain Algorithm 1 tree
#: grows by at most one step per iteration, so a channel has at most ``max_iterations`` steps
#: of at most :data:`GARG_STEP_TWIST` each (:func:`garg_settings` checks the budget).
GARG_TOTAL_TORSION = 1.0e6
#: RRT seconds per one-channel ribbon by default: less than the planner's own default, since
#: blocked channels are an expected outcome here and each spends its whole budget.
BASELINE_TIME_LIMIT = 10.0
#: Planning orders of the baseline (the RRT's ``given`` is accepted too).
BASELINE_ORDERS = ("farthest", "nearest")


@dataclass(frozen=True)
class BaselinePlan:
    """The baseline's planning outcome.

    Attributes:
        rrt: the sequential RRT's results, one per one-channel ribbon.
        plan: the plan (``ribbonplan/plan-1``) of the derived scenario, not yet verified.
    """

    rrt: RRTResult
    plan: Plan


@dataclass(frozen=True)
class BaselineRun:
    """Everything :func:`run_baseline` produced.

    Attributes:
        scenario_path: where the derived scenario belongs, ``DIR/<name>-single.yaml`` (not
            written: :func:`write_baseline` writes it).
        plan_path: where its plan belongs, ``DIR/<name>-single.json`` (not written).
        problem: the derived scenario, loaded from ``scenario_text`` as from
            ``scenario_path``.
        rrt: the RRT's results.
        plan: the plan of ``problem``.
        scenario_text: the derived scenario file's text (YAML).
    """

    scenario_path: Path
    plan_path: Path
    problem: Problem
    rrt: RRTResult
    plan: Plan
    scenario_text: str


def garg_settings(**options: Any) -> RRTSettings:
    """The RRT settings of the ``garg`` baseline: plain Algorithm 1 of the paper, with
    ``options`` (seed, order, time_limit, max_iterations) on top.

    One extension per sample (``connect_steps=1``: no connect), one entry target per goal
    iteration (``goal_candidates=1``), no dynamic domain (``domain_radius=inf``, so the
    lookahead restricts nothing), the paper's reachability distance (``twist_aware=False``),
    no restarts (``restart_iterations=0``), no bridge samples (``bridge_pairs=0``), controls
    uniform within their bounds (``zero_probability=0``, ``steer_probability=0``), no passage
    iterations (``passage_bias=0``) and one attempt (``attempts=1``: no re-planning). The 5%
    goal bias and the K sampled controls of which the one closest to the target is kept are
    Algorithm 1's own.

    Raises:
        ValueError: a setting is invalid, or ``max_iterations`` is so large that the total
            torsion bound :data:`GARG_TOTAL_TORSION` could bind.
    """
    settings = RRTSettings(**{**_GARG_PLAIN, **options})
    if settings.max_iterations * GARG_STEP_TWIST >= GARG_TOTAL_TORSION:
        raise ValueError(
            f"max_iterations {settings.max_iterations} could reach the total torsion bound "
            f"{GARG_TOTAL_TORSION:g} rad of the garg baseline"
        )
    return settings


#: The settings :func:`garg_settings` fixes.
_GARG_PLAIN: dict[str, Any] = dict(
    connect_steps=1,
    goal_candidates=1,
    domain_radius=math.inf,
    twist_aware=False,
    restart_iterations=0,
    bridge_pairs=0,
    zero_probability=0.0,
    steer_probability=0.0,
    passage_bias=0.0,
    attempts=1,
)


def garg_limits(limits: Limits) -> dict[str, float]:
    """The ``garg`` baseline's limits (mm, 1/mm, rad): the scenario's step and curvature bounds,
    and torsion bounds that never bind (curvature-only kinematics, as for a round tube): a
    twist of up to :data:`GARG_STEP_TWIST` per step of ``max_step`` and a total of
    :data:`GARG_TOTAL_TORSION`."""
    return {
        **limits.model_dump(mode="json"),
        "max_torsion": GARG_STEP_TWIST / limits.max_step,
        "max_total_torsion": GARG_TOTAL_TORSION,
    }


def derive_single_channel(
    problem: Problem,
    mesh_base: Path | None = None,
    margin: float = SINGLE_CHANNEL_MARGIN,
    method: str = "ribbonplan",
) -> dict[str, Any]:
    """The single-channel scenario document (plain data, format ``ribbonplan/scenario-1``).

    Implant, entry, obstacles, tumours, weights, coverage grid, printing profile and
    clearance are the scenario's; the name is ``<name>-single`` (``ribbonplan``) or
    ``<name>-garg``; ribbon ``R`` with ``c`` channels of pitch ``p`` becomes ribbons ``R.0``
    ... ``R.<c-1>`` of one channel each with R's tangent, binormal and dwell length, ``R.k``
    starting at ``p0 + o_k b`` (``b`` the unit binormal):

    * ``ribbonplan``: ``o_k = -(c p) / 2 + (k + 1/2) p`` (channel k's centre line), width
      ``p - clearance - margin`` (neighbouring dwell segments ``clearance + margin`` apart),
      the ribbon's thickness and the scenario's limits;
    * ``garg``: width and thickness ``w = max(p, lumen)``, ``o_k = (k - (c - 1) / 2) (w +
      clearance + margin)``, and :func:`garg_limits`.

    Args:
        problem: a loaded scenario (its validated model ``problem.scenario`` is dumped).
        mesh_base: mesh paths are rewritten relative to this folder (where the document will
            be written); absolute when ``None``.
        margin: extra gap (mm) between neighbouring dwell segments, :data:`SINGLE_CHANNEL_MARGIN`
            by default; 0 leaves exactly the clearance (which the RRT cannot start from).
        method: one of :data:`BASELINE_METHODS`.

    Raises:
        ValueError: an unknown method, a negative margin, or (``ribbonplan``) ``clearance +
            margin`` not below the pitch.
    """
    scenario = problem.scenario
    if method not in BASELINE_METHODS:
        raise ValueError(f"method must be one of {', '.join(BASELINE_METHODS)}, got {method!r}")
    document = scenario.model_dump(mode="json", exclude_none=True)
    document["name"] = f"{scenario.name}{SUFFIXES[method]}"
    width, spacing, offsets = _layout(problem, margin, method)
    document["channel"]["pitch"] = width
    if method == "garg":
        document["channel"]["thickness"] = width
        document["limits"] = garg_limits(scenario.limits)
    document["note"] = (
        f"Single-channel baseline ({method}, after Garg et al.) of scenario {scenario.name!r}: "
        f"every channel is a one-channel ribbon <ribbon>.<k> of width {width:g} mm, dwell "
        f"segments {spacing:g} mm apart."
    )
    document["ribbons"] = [
        ribbon
        for spec, raw in zip(problem.ribbons, document["ribbons"], strict=True)
        for ribbon in _split_ribbon(raw, spec.start, offsets(spec))
    ]
    source_dir = mesh_folder(problem.source)
    for shape in _shapes(document):
        _rebase_meshes(shape, source_dir, mesh_base)
    return document


def _layout(
    problem: Problem, margin: float, method: str
) -> tuple[float, float, Callable[[RibbonSpec], np.ndarray]]:
    """The single channels' width (mm), the spacing (mm) of a group's dwell segments and the
    offsets (mm, along the binormal) of a ribbon's channels, for ``method``."""
    scenario = problem.scenario
    pitch, clearance = scenario.channel.pitch, scenario.clearance
    if method == "garg":
        if margin < 0:
            raise ValueError(f"the margin must be at least 0 mm, got {margin} mm")
        width = max(pitch, scenario.printing.lumen)
        spacing = width + single_channel_gap(clearance, margin)
        return (
            width,
            spacing,
            lambda spec: (np.arange(spec.channels) - (spec.channels - 1) / 2) * spacing,
        )
    if not 0 <= margin < pitch - clearance:
        raise ValueError(
            f"the clearance {clearance} mm plus the margin {margin} mm leave no room for single "
            f"channels of pitch {pitch} mm"
        )
    return pitch - single_channel_gap(clearance, margin), pitch, RibbonSpec.channel_offsets


def _split_ribbon(raw: dict[str, Any], start: np.ndarray, offsets: np.ndarray) -> list[dict]:
    """One-channel ribbon documents of one ribbon document ``raw``, at ``offsets`` (c,) (mm)
    along the binormal of its start pose ``start`` (4, 4)."""
    position, binormal = start[:3, 3], start[:3, 2]
    ribbons = []
    for k, offset in enumerate(offsets):
        channel = {**copy.deepcopy(raw), "name": f"{raw['name']}.{k}", "channels": 1}
        channel["start"]["position"] = (position + offset * binormal).tolist()
        ribbons.append(channel)
    return ribbons


def _shapes(document: dict[str, Any]) -> list[dict[str, Any]]:
    """The top-level shape documents of a scenario document (implant, obstacles, tumours)."""
    return [document["implant"], *document.get("obstacles", []), *document.get("tumors", [])]


def _rebase_meshes(shape: dict[str, Any], source_dir: Path, base: Path | None) -> None:
    """Rewrite, in place, the mesh paths of a shape document (relative to ``source_dir``) as
    absolute paths, or relative to ``base``."""
    if "mesh" in shape:
        full = (source_dir / shape["mesh"]["path"]).resolve()
        shape["mesh"]["path"] = str(full if base is None else os.path.relpath(full, base))
    for part in shape.get("union", []):
        _rebase_meshes(part, source_dir, base)


def baseline_paths(
    problem: Problem, out_dir: str | Path, method: str = "ribbonplan"
) -> tuple[Path, Path]:
    """``(DIR/<name><suffix>.yaml, DIR/<name><suffix>.json)``: the derived scenario and its
    plan, the suffix ``-single`` (``ribbonplan``) or ``-garg``, the name as
    :func:`~ribbonplan.io.files.file_stem` makes it a file name."""
    stem = file_stem(f"{problem.name}{SUFFIXES[method]}")
    folder = Path(out_dir)
    return folder / f"{stem}.yaml", folder / f"{stem}.json"


def write_single_channel_scenario(
    problem: Problem,
    out_dir: str | Path,
    margin: float = SINGLE_CHANNEL_MARGIN,
    method: str = "ribbonplan",
) -> Path:
    """Write the single-channel scenario of ``problem`` (:func:`derive_single_channel`) to
    :func:`baseline_paths`' YAML path atomically (a temporary file renamed over it), mesh
    paths relative to ``DIR``; returns the path. Load it with
    :func:`~ribbonplan.io.scenario.load_scenario`.

    Raises:
        ValueError: as :func:`derive_single_channel`.
    """
    path, _ = baseline_paths(problem, out_dir, method)
    text = single_channel_text(problem, out_dir, margin, method)
    return write_atomically(path, lambda temporary: temporary.write_text(text, "utf-8"))


def single_channel_text(
    problem: Problem,
    out_dir: str | Path,
    margin: float = SINGLE_CHANNEL_MARGIN,
    method: str = "ribbonplan",
) -> str:
    """The YAML text of the single-channel scenario of ``problem``
    (:func:`derive_single_channel`) as a file in ``out_dir``: mesh paths relative to it.

    Raises:
        ValueError: as :func:`derive_single_channel`.
    """
    document = derive_single_channel(problem, Path(out_dir).resolve(), margin, method)
    return yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=100)


def plan_baseline(
    problem: Problem,
    order: str = "farthest",
    seed: int = 0,
    time_limit: float = BASELINE_TIME_LIMIT,
    progress: Progress | None = None,
    max_iterations: int | None = None,
    method: str = "ribbonplan",
) -> BaselinePlan:
    """Plan a single-channel scenario with the sequential RRT, earlier channels as obstacles,
    in one attempt (no prioritised re-planning, ``RRTSettings.attempts``: as Garg et al.);
    ``garg`` with :func:`garg_settings`, ``ribbonplan`` with the RRT's other defaults.

    Args:
        problem: the derived scenario (every ribbon one channel), loaded.
        order: ``farthest`` (from the entry region) or ``nearest`` first (or ``given``).
        seed: the RRT's random seed (>= 0).
        time_limit: RRT seconds per one-channel ribbon.
        progress: optional ``(ribbon_name, iteration, tree_size) -> None`` (see
            :func:`~ribbonplan.planning.plan_rrt`).
        max_iterations: RRT iterations per ribbon; the RRT's default when ``None``.
        method: one of :data:`BASELINE_METHODS`.

    Raises:
        ValueError: a ribbon has more than one channel, or a setting is invalid.
    """
    several = [spec.name for spec in problem.ribbons if spec.channels != 1]
    if several:
        raise ValueError(f"not a single-channel scenario: ribbons {several} have channels > 1")
    # One attempt: Garg et al. plan the channels once, in the chosen order (no re-planning).
    options: dict[str, Any] = dict(order=order, seed=seed, time_limit=time_limit, attempts=1)
    if max_iterations is not None:
        options["max_iterations"] = max_iterations
    settings = garg_settings(**options) if method == "garg" else RRTSettings(**options)
    result = plan_rrt(problem, settings, progress=progress)
    return BaselinePlan(result, result.to_plan(problem))


def run_baseline(
    problem: Problem,
    out_dir: str | Path,
    order: str = "farthest",
    seed: int = 0,
    time_limit: float = BASELINE_TIME_LIMIT,
    progress: Progress | None = None,
    max_iterations: int | None = None,
    margin: float = SINGLE_CHANNEL_MARGIN,
    method: str = "ribbonplan",
) -> BaselineRun:
    """Derive the single-channel scenario of ``problem`` as a file in ``out_dir``
    (:func:`single_channel_text`, with ``margin`` and ``method``), load it as that file would
    load and plan it (:func:`plan_baseline`, with the other arguments). Nothing is written:
    verify the plan, then :func:`write_baseline` writes the scenario and the plan together.

    Raises:
        ValueError: as :func:`derive_single_channel` and :func:`plan_baseline`.
        ScenarioError: the derived scenario does not load: for ``garg``, the spacing of a
            group puts a dwell segment outside the implant or into another (the group does
            not fit); for ``ribbonplan`` it loads whenever the original does.
    """
    scenario_path, plan_path = baseline_paths(problem, out_dir, method)
    text = single_channel_text(problem, out_dir, margin, method)
    single = load_scenario_text(text, scenario_path)
    planned = plan_baseline(single, order, seed, time_limit, progress, max_iterations, method)
    return BaselineRun(scenario_path, plan_path, single, planned.rrt, planned.plan, text)


def write_baseline(run: BaselineRun, plan: Plan | None = None) -> tuple[Path, Path]:
    """Write the derived scenario of ``run`` and ``plan`` (by default ``run.plan``; give the
    verified one) to ``run.scenario_path`` and ``run.plan_path``, all or nothing (staged in
    a temporary folder and moved in together); the two paths.

    Raises:
        OutputError: naming the folder when it cannot be written.
    """
    with staged_directory(run.scenario_path.parent) as staging:
        (staging / run.scenario_path.name).write_text(run.scenario_text, "utf-8")
        write_plan(run.plan if plan is None else plan, staging / run.plan_path.name)
    return run.scenario_path, run.plan_path
