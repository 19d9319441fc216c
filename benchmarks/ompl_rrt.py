"""Benchmark: our RRT against OMPL's ``control::RRT`` on single ribbons, per ribbon and per
iteration, and whether each planner's ribbons pass the dense verifier.

OMPL is set up as a typical user of its Python bindings would: the state is SE(3) (position
in the implant's bounding box, a quaternion) with the curvature and torsion spent so far as two
bounded extra coordinates (so the totals are bounds of the state space); a control is
``(kappa, tau)`` (1/mm, within the scenario's bounds) held for one propagation step of the
planner's step length (mm, speed 1 mm per unit time), propagated by
:func:`ribbonplan.kinematics.propagate`; a state is valid when it is within the bounds and a
short piece (:data:`BODY` mm) of the ribbon's cross-section at it lies inside the implant and
keeps the RRT's distance from the wall, the obstacles and the dwell box (our coal checker,
:class:`~ribbonplan.planning.rrt.validity.PieceChecker`); the goal is a region: the entry
plane crossed within the entry region (shrunk by the same distance), within the exit angle,
to a tolerance of half a step (states beyond the plane are rarely reached).
OMPL's defaults otherwise (goal bias 0.05 towards goal samples, SE(3) distance for the
nearest node). OMPL checks states, not the swept volume between them, and
ends beyond the entry plane, so its ribbons are expected to fail the dense verifier; the
verdict (:func:`ribbonplan.verifier.verify_plan`) is reported for both planners.

Each seed runs both planners on each scenario, alternating which goes first (interleaved, so a
busy machine slows both alike). Times are the planners' own, per ribbon (s: wall clock and the
process's CPU time, which a shared machine inflates less; the ratio is of CPU times) and per
iteration (CPU ms: OMPL's iterations are its propagations, ours the RRT's iterations, each of
which steers a whole connect). A run that does not reach the goal counts its whole budget.
The process is pinned to one core with one BLAS thread. OMPL is not a dependency of
ribbonplan: install its bindings (PyPI ``ompl``) beside ribbonplan, e.g.::

    python3 -m venv /tmp/ompl-venv
    /tmp/ompl-venv/bin/pip install ompl -e .
    /tmp/ompl-venv/bin/python -m benchmarks.ompl_rrt --seeds 10

Lengths are millimetres, angles radians, times seconds unless stated.
"""

from __future__ import annotations

from benchmarks.one_core import command, machine, pin_one_core  # first: one BLAS thread

# isort: split
import argparse
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ribbonplan.geometry.ribbon import (
    cross_section_corners,
    dwell_vertices,
    piece_vertices,
    section_corner_radius,
)
from ribbonplan.io.scenario import load_scenario
from ribbonplan.kinematics import pose_from_frame, propagate
from ribbonplan.planning.rrt import RRTSettings, plan_rrt
from ribbonplan.planning.rrt.sampling import entry_points
from ribbonplan.planning.rrt.validity import PieceChecker
from ribbonplan.plans import Plan, RibbonPlan, solved_ribbon
from ribbonplan.problem import Problem
from ribbonplan.status import SOLVED
from ribbonplan.tolerances import rrt_distance
from ribbonplan.verifier import verify_plan

try:
    from ompl import base as ob
    from ompl import control as oc
    from ompl import util as ou
except ImportError as error:  # pragma: no cover - a benchmark, not a dependency
    raise SystemExit(
        f"benchmarks.ompl_rrt needs OMPL's Python bindings (pip install ompl): {error}"
    ) from error

#: Length (mm) along the tangent of the piece of cross-section a state is checked as.
BODY = 0.1
#: The scenarios of the comparison: single narrow ribbons.
SCENARIOS = ("narrow-passage", "two-walls")
#: mm of goal distance per rad of exit angle beyond the bound.
ANGLE_WEIGHT = 10.0


@dataclass(frozen=True)
class Outcome:
    """One planner's run on one ribbon.

    Attributes:
        solved: whether the planner reached the goal within its limits.
        seconds: the planner's wall-clock time for the ribbon (s).
        cpu: the process's CPU time for it (s), which other work on the machine inflates less.
        iterations: its iterations (OMPL: propagations).
        valid: whether the ribbon passes the dense verifier (False when not solved).
        rules: the verifier's broken rule names (empty when valid or not solved).
    """

    solved: bool
    seconds: float
    cpu: float
    iterations: int
    valid: bool
    rules: tuple[str, ...]

    @property
    def per_iteration(self) -> float:
        """CPU milliseconds per iteration."""
        return 1e3 * self.cpu / max(self.iterations, 1)


def verdict(problem: Problem, ribbon: RibbonPlan) -> tuple[bool, tuple[str, ...]]:
    """Whether the one ``ribbon`` of ``problem`` passes the dense verifier, and the broken
    rules' names."""
    report = verify_plan(problem, Plan(problem.name, 1.0, (ribbon,), {}))
    return report.valid, tuple(sorted({v.rule_name for v in report.violations}))


# ----------------------------------------------------------------------------- ours


def run_ours(problem: Problem, seed: int, time_limit: float) -> Outcome:
    """Our RRT on the problem's one ribbon."""
    started = time.process_time()
    result = plan_rrt(problem, RRTSettings(seed=seed, time_limit=time_limit, attempts=1))
    cpu = time.process_time() - started
    ribbon = result.ribbons[0]
    solved = ribbon.status == SOLVED
    valid, rules = verdict(problem, ribbon) if solved else (False, ())
    iterations = int(ribbon.extra["rrt"]["iterations"])
    return Outcome(solved, result.ribbon_times[0], cpu, iterations, valid, rules)


# ----------------------------------------------------------------------------- OMPL


def _to_matrix(se3) -> np.ndarray:
    """The (4, 4) pose (mm) of an OMPL SE(3) state."""
    q = se3.rotation()
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), se3.getX()],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w), se3.getY()],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y), se3.getZ()],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _set_pose(se3, pose: np.ndarray) -> None:
    """Write the (4, 4) pose (mm) into an OMPL SE(3) state (Shepperd's quaternion)."""
    m = pose[:3, :3]
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        v = [0.0, 0.0, 0.0]
        v[i], v[j], v[k] = s / 4, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
        q = ((m[k, j] - m[j, k]) / s, *v)
    rotation = se3.rotation()
    rotation.w, rotation.x, rotation.y, rotation.z = (float(c) for c in q)
    se3.setXYZ(float(pose[0, 3]), float(pose[1, 3]), float(pose[2, 3]))


class _OmplRibbon:
    """OMPL's control::RRT set up for ribbon 0 of a problem (see the module docstring)."""

    def __init__(self, problem: Problem, step_length: float, seed: int) -> None:
        self.problem, self.spec = problem, problem.ribbons[0]
        self.step_length = step_length
        self.checker = PieceChecker(problem, rrt_distance(problem.clearance))
        dwells = np.stack([dwell_vertices(spec) for spec in problem.ribbons])
        self.checker.fixed.add(dwells, 0.0, np.arange(len(problem.ribbons)))  # as our RRT
        self.propagations = 0
        limits = problem.limits
        self.space = ob.CompoundStateSpace()
        self.space.addSubspace(_bounded(ob.SE3StateSpace(), *problem.implant.mesh.bounds), 1.0)
        totals = (limits.max_total_curvature, limits.max_total_torsion)
        self.space.addSubspace(_bounded(ob.RealVectorStateSpace(2), (0, 0), totals), 0.0)
        self.controls = _bounded(
            oc.RealVectorControlSpace(self.space, 2),
            (-limits.max_curvature, -limits.max_torsion),
            (limits.max_curvature, limits.max_torsion),
        )
        self.setup = oc.SimpleSetup(self.controls)
        self.info = self.setup.getSpaceInformation()
        self.setup.setStateValidityChecker(self.valid)
        self.setup.setStatePropagator(self.propagate)
        self.info.setPropagationStepSize(step_length)
        self.info.setMinMaxControlDuration(1, 1)
        start = self.space.allocState()
        _set_pose(start[0], self.spec.start)
        start[1][0] = start[1][1] = 0.0
        self.setup.setStartState(start)
        self.goal = _EntryGoal(
            self.info, problem, self.spec, self.checker.distance, step_length / 2, seed
        )
        self.setup.setGoal(self.goal)
        self.setup.setPlanner(oc.RRT(self.info))

    def propagate(self, start, control, duration: float, result) -> None:
        """One step of ``duration`` mm with curvature and torsion ``control``."""
        self.propagations += 1
        kappa, tau = control[0], control[1]
        step = np.array([duration, duration * kappa, duration * tau])
        _set_pose(result[0], propagate(_to_matrix(start[0]), step))
        result[1][0] = start[1][0] + abs(step[1])
        result[1][1] = start[1][1] + abs(step[2])

    def valid(self, state) -> bool:
        """Within the bounds, inside the implant and clear (the piece at the state)."""
        if not self.info.satisfiesBounds(state):
            return False
        pose = _to_matrix(state[0])
        ahead = pose.copy()
        ahead[:3, 3] += BODY * pose[:3, 0]
        body = piece_vertices(np.stack([pose, ahead]), self.spec.width, self.spec.thickness)
        depth, problem = self.problem.depth_bound, self.problem
        if not depth.contains(body[0].mean(axis=0)[None], problem.extended_implant)[0]:
            return False
        return not self.checker.blocked(body, np.zeros(1), 0)[0]

    def solve(self, time_limit: float) -> Outcome:
        """Plan; the outcome with the verifier's verdict on the path found."""
        started, cpu_started = time.perf_counter(), time.process_time()
        self.setup.solve(time_limit)
        seconds, cpu = time.perf_counter() - started, time.process_time() - cpu_started
        if not self.setup.haveExactSolutionPath():
            return Outcome(False, seconds, cpu, self.propagations, False, ())
        valid, rules = verdict(self.problem, self._ribbon(self.setup.getSolutionPath()))
        return Outcome(True, seconds, cpu, self.propagations, valid, rules)

    def _ribbon(self, path) -> RibbonPlan:
        """The solved ribbon of an OMPL control path."""
        poses = np.stack([_to_matrix(path.getState(i)[0]) for i in range(path.getStateCount())])
        steps = []
        for i in range(path.getControlCount()):
            control, duration = path.getControl(i), path.getControlDuration(i)
            steps.append([duration, duration * control[0], duration * control[1]])
        return solved_ribbon(self.spec, poses, np.array(steps))


class _EntryGoal(ob.GoalSampleableRegion):
    """The entry region as a goal: past the entry plane, inside the region shrunk by the
    margin, within the exit angle; the distance sums the shortfalls (mm; the angle's weighted
    by :data:`ANGLE_WEIGHT` mm/rad) and may be up to ``tolerance`` mm (half a step). Goal
    samples (for the goal bias) are poses on the plane, uniform in the shrunk region, their
    tangent along the normal, a uniform roll."""

    def __init__(
        self, info, problem: Problem, spec, margin: float, tolerance: float, seed: int
    ) -> None:
        super().__init__(info)
        self.entry, self.spec, self.margin = problem.entry, spec, margin
        self.inset = margin + section_corner_radius(spec.width, spec.thickness)
        self.rng = np.random.default_rng(seed)
        self.setThreshold(tolerance)

    def sampleGoal(self, state) -> None:
        entry = self.entry
        point = entry_points(self.rng, entry, 1, self.inset, 0.0)[0]
        roll = self.rng.uniform(0.0, 2.0 * math.pi)
        binormal = math.cos(roll) * entry.u + math.sin(roll) * entry.v
        _set_pose(state[0], pose_from_frame(point, entry.normal, binormal))
        state[1][0] = state[1][1] = 0.0

    def maxSampleCount(self) -> int:
        return 1 << 30

    def distanceGoal(self, state) -> float:
        pose = _to_matrix(state[0])
        entry = self.entry
        corners = cross_section_corners(pose, self.spec.width, self.spec.thickness)
        short = max(0.0, -float(entry.plane_offset(pose[:3, 3])))
        short += max(0.0, self.margin - float(entry.inside_margin(corners).min()))
        angle = float(entry.exit_angle(pose[:3, 0]))
        return short + ANGLE_WEIGHT * max(0.0, angle - entry.max_exit_angle)


def _bounded(space, low: Sequence[float], high: Sequence[float]):
    """``space`` with real-vector bounds ``low`` .. ``high``."""
    bounds = ob.RealVectorBounds(len(low))
    for i, (a, b) in enumerate(zip(low, high, strict=True)):
        bounds.setLow(i, float(a))
        bounds.setHigh(i, float(b))
    space.setBounds(bounds)
    return space


def run_ompl(problem: Problem, seed: int, time_limit: float) -> Outcome:
    """OMPL's control::RRT on the problem's one ribbon (its goal samples drawn with ``seed``)."""
    step_length = RRTSettings().resolved_step_length(problem)
    return _OmplRibbon(problem, step_length, seed).solve(time_limit)


# ----------------------------------------------------------------------------- report


def summary(outcomes: Sequence[Outcome]) -> str:
    """Solved, verified, median wall and CPU s per ribbon, CPU ms per iteration, iterations."""
    seconds = statistics.median(o.seconds for o in outcomes)
    cpu = statistics.median(o.cpu for o in outcomes)
    per = statistics.median(o.per_iteration for o in outcomes)
    iterations = statistics.median(o.iterations for o in outcomes)
    solved = sum(o.solved for o in outcomes)
    valid = sum(o.valid for o in outcomes)
    return f"{solved:>6d} {valid:>5d} {seconds:9.3f} {cpu:9.3f} {per:9.3f} {iterations:8.0f}"


def compare(names: Sequence[str], seeds: int, time_limit: float) -> None:
    """Run both planners on every scenario and seed, interleaved, and print the table."""
    problems = {name: load_scenario(name) for name in names}
    planners = {"ours": run_ours, "ompl": run_ompl}
    outcomes = {label: {name: [] for name in names} for label in planners}
    rules: dict[str, set[str]] = {name: set() for name in names}
    for seed in range(seeds):
        for name in names:
            labels = list(planners) if seed % 2 == 0 else list(planners)[::-1]
            for label in labels:
                outcome = planners[label](problems[name], seed, time_limit)
                outcomes[label][name].append(outcome)
                print(f"  seed {seed} {name} {label}: {outcome}", flush=True)
            rules[name].update(outcomes["ompl"][name][-1].rules)
    ours, ompl = outcomes["ours"], outcomes["ompl"]
    head = (
        f"{'solved':>6s} {'valid':>5s} {'s/ribbon':>9s} {'cpu s':>9s} {'ms/iter':>9s} {'iters':>8s}"
    )
    print(f"\n{'scenario':16s} {'planner':8s} {head} {'ratio':>6s}")
    for name in names:
        ratio = statistics.median(o.cpu for o in ours[name]) / statistics.median(
            o.cpu for o in ompl[name]
        )
        print(f"{name:16s} {'ours':8s} {summary(ours[name])} {ratio:6.2f}")
        print(f"{name:16s} {'ompl':8s} {summary(ompl[name])}")
        print(f"{'':16s} OMPL's ribbons break: {', '.join(sorted(rules[name])) or 'nothing'}")


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's command line."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.ompl_rrt", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=list(SCENARIOS),
        metavar="NAME",
        help="built-in single-ribbon scenarios (default: narrow-passage two-walls)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=RRTSettings().time_limit,
        help=f"seconds per ribbon for both planners (default {RRTSettings().time_limit:g})",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit code."""
    args = build_parser().parse_args(argv)
    pinned = pin_one_core()
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(1)
    print(f"command: {command('benchmarks.ompl_rrt')}")
    print(f"machine: {machine()} ({pinned})")
    print("ratio: our median CPU seconds per ribbon over OMPL's (ms/iter: CPU)")
    compare(args.scenarios, args.seeds, args.time_limit)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
