"""Every setting of the sequential RRT (:func:`ribbonplan.planning.rrt.plan_rrt`), in one record.

Like OMPL's declared planner parameters, each tuning of the search is a documented field of
:class:`RRTSettings` with its unit, validated when the settings are made and overridable per
run (``RRTSettings(seed=3, connect_steps=50)``). The defaults were measured with
``benchmarks/rrt.py`` on the built-in scenarios; a changed tuning changes the plans of a seed.
Lengths are millimetres, angles radians, times seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np

from ribbonplan.problem import Problem

__all__ = ["CLOCKS", "ORDERS", "RRTSettings"]

#: Ribbon orders: as given, farthest from the entry region first, nearest first.
ORDERS = ("given", "farthest", "nearest")
#: The clocks a time limit can be measured on (seconds): elapsed time, or the CPU time of
#: this process (which other programs on a loaded machine do not use up).
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}


@dataclass(frozen=True)
class RRTSettings:
    """Settings of :func:`~ribbonplan.planning.rrt.plan_rrt`.

    Attributes:
        seed: seed of every random draw (>= 0); ribbon ``i`` draws from ``(seed, i)``.
        time_limit: seconds allowed per ribbon (> 0, may be ``inf``), on ``clock``.
        clock: what ``time_limit`` is measured on, one of :data:`CLOCKS`: ``wall`` (elapsed)
            or ``cpu`` (this process's CPU time: a plan then depends far less on the load of
            a shared machine; only ``max_iterations`` makes it independent of the machine).
        max_iterations: iterations (target points) allowed per ribbon (>= 1).
        controls_per_extension: K, the step controls sampled per extension (>= 1).
        goal_bias: the fraction of target points drawn from the entry region, in [0, 1].
        step_length: length (mm) of every step but the last; ``None`` is the scenario's
            ``max_step``.
        order: planning order of the ribbons, one of :data:`ORDERS`, by the distance of
            their start positions to the entry region.
        attempts: how many times the sequence may be planned (>= 1). When a ribbon fails
            after another was solved (which may block it), the sequence is planned again
            with fresh draws and the failed ribbons first (prioritised planning); the attempt
            with the most solved ribbons is returned. The time limit applies per ribbon and
            attempt; in every attempt but the last, a ribbon planned after a solved one gives
            up after ``blocked_iterations`` iterations.
        blocked_iterations: iterations (>= 1) after which a ribbon planned after a solved one
            gives up, in every attempt but the last: blocked ribbons then reach the next
            attempt quickly.
        connect_steps: steps (>= 1) a target is followed in a row ("connect"); free-space
            targets until the tree is within one step of them.
        first_run: steps (>= 1) a connect steers before it checks their edges at once, then
            twice as many, and so on (one check of several edges costs little more than one
            of a single edge).
        goal_candidates: entry targets (>= 1) drawn per goal iteration; the one the tree
            reaches by the shortest arc is connected to (ribbons then land where they
            naturally head, not across the implant).
        domain_radius: after an extension from a node fails, only targets this close (mm,
            > 0) may select the node (its dynamic domain).
        lookahead: a new node whose straight continuation for this long (mm, finite, > 0) is
            not clear gets the restricted domain at once: nodes facing a wall then stop
            serving far targets (which they cannot reach) before they fail, so that far
            targets go to nodes with room ahead. (Nodes grown towards the entry region skip
            the check: it halves the queries on implant-fig8.)
        twist_aware: whether the nearest-node search counts the straight run a node needs to
            twist its normal towards the target (:func:`~.tree.twist_lead`); the paper's
            distance (False) ignores torsion.
        twist_tolerance: targets closer (mm, finite, >= 0) than this to a node's tangent line
            need no twist in that search.
        restart_iterations: iterations (>= 0) after which a tree that has not reached the goal
            is grown anew (then ``restart_growth`` times as many, and so on); 0 never
            restarts.
        restart_growth: the factor (int >= 1) by which each restart's iterations grow.
        prefilter_min_nodes: trees with at least this many nodes (>= ``prefilter_neighbours``)
            use a k-d tree prefilter in the nearest-node search.
        prefilter_neighbours: Euclidean neighbours (>= 1) the prefilter evaluates first to
            bound the reachability distance.
        prefilter_rebuild: the prefilter's k-d tree is rebuilt once this many nodes (>= 1)
            were added since its last build.
        prefilter_backoff: after the prefilter fails to narrow a search down (to half the
            tree), it is skipped for this many searches (>= 0).
        initial_capacity: nodes (>= 1) a tree has room for at first (doubled when full);
            it changes no plan, only memory and copying.
        batch_size: draws (>= 1) per batch of uniforms, entry targets and goal coins, and the
            candidate free-space targets of a full batch (before rejection).
        first_batch_size: candidate free-space targets of a tree's first batch (in [1,
            ``batch_size``]); each next batch is twice as large up to ``batch_size`` (short
            runs test fewer points).
        bridge_pairs: bridge-test pairs (>= 0) drawn per full batch, one end uniform in an
            obstacle's bounding box (see ``TargetSampler.bridge_points``); 0 draws none.
        bridge_scale: the standard deviation (mm, finite, > 0) of the other end's offset.
        max_empty_batches: batches (>= 1) drawn in a row without a single free point before
            free targets are given up (every target is then an entry target).
        zero_probability: probability, in [0, 1], that a sampled turn or twist is exactly
            zero. Uniform draws alone spend about half the bound on every step and exhaust
            the total curvature long before the entry.
        steer_probability: probability, in [0, 1], that a sampled twist is the one turning the
            normal towards the target (when there is one; the rest are zero or uniform).
            Random twists spend the torsion budget: 0.65 rather than 0.5 took fewer
            iterations on narrow-passage for a few more on homotopy and two-walls, which need
            far fewer (``python -m benchmarks.rrt`` reports the iterations per scenario).
        twist_hysteresis: the twist towards the target keeps the sign of the node's last twist
            when that way round is at most this much (rad, finite, >= 0) longer than a quarter
            turn (so that twisting does not dither).
        passage_bias: the fraction, in [0, 1], of iterations after ``passage_after`` that are
            passage iterations (when the problem has narrow passages, :mod:`.passages`): the
            node nearest to a passage's approach point follows the passage's line (a
            pure-pursuit aim ``passage_lookahead`` mm ahead) while it twists its normal across
            the gap. 0 never runs one.
        passage_after: iterations (>= 0) of a ribbon before passage iterations begin (ribbons
            solved sooner are planned exactly as without them).
        passage_points: bridge-test midpoints (>= 1) a ribbon's passages are found at, of
            ``bridge_pairs`` pairs drawn from their own generator.
        passage_lead: how far (mm, finite, > 0) before a passage's centre its line begins.
        passage_lookahead: how far ahead (mm, finite, > 0) along the line the aim lies.
    """

    seed: int = 0
    time_limit: float = 30.0
    clock: str = "wall"
    max_iterations: int = 50_000
    controls_per_extension: int = 16
    goal_bias: float = 0.05
    step_length: float | None = None
    order: str = "given"
    attempts: int = 3
    blocked_iterations: int = 2000
    connect_steps: int = 100
    first_run: int = 2
    goal_candidates: int = 8
    domain_radius: float = 5.0
    lookahead: float = 10.0
    twist_aware: bool = True
    twist_tolerance: float = 2.0
    restart_iterations: int = 1500
    restart_growth: int = 2
    prefilter_min_nodes: int = 2048
    prefilter_neighbours: int = 16
    prefilter_rebuild: int = 256
    prefilter_backoff: int = 16
    initial_capacity: int = 1024
    batch_size: int = 1024
    first_batch_size: int = 128
    bridge_pairs: int = 16384
    bridge_scale: float = 5.0
    max_empty_batches: int = 20
    zero_probability: float = 0.25
    steer_probability: float = 0.65
    twist_hysteresis: float = 1.0
    passage_bias: float = 0.2
    passage_after: int = 200
    passage_points: int = 32
    passage_lead: float = 12.0
    passage_lookahead: float = 6.0

    def __post_init__(self) -> None:
        """Check every value, in field order; ``ValueError`` names the first bad one."""
        for field in fields(self):
            ok, must = _RULES[field.name]
            value = getattr(self, field.name)
            if not ok(value):
                raise ValueError(f"{field.name} {must}, got {value!r}")
        if self.first_batch_size > self.batch_size:
            raise ValueError(
                f"first_batch_size must be at most batch_size {self.batch_size}, "
                f"got {self.first_batch_size!r}"
            )
        if self.prefilter_min_nodes < self.prefilter_neighbours:
            raise ValueError(
                f"prefilter_min_nodes must be at least prefilter_neighbours "
                f"{self.prefilter_neighbours}, got {self.prefilter_min_nodes!r}"
            )

    def resolved_step_length(self, problem: Problem) -> float:
        """The step length (mm) for ``problem``; ``ValueError`` if above its ``max_step``."""
        step = problem.limits.max_step if self.step_length is None else float(self.step_length)
        if step > problem.limits.max_step:
            raise ValueError(
                f"step_length {step} mm exceeds the scenario's max_step {problem.limits.max_step}"
            )
        return step


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _int_at_least(low: int) -> Callable[[object], bool]:
    return lambda value: _is_int(value) and value >= low


def _positive(finite: bool) -> Callable[[object], bool]:
    return lambda value: _is_number(value) and value > 0 and (not finite or value < math.inf)


def _finite_at_least_zero(value: object) -> bool:
    return _is_number(value) and 0 <= value < math.inf


def _fraction(value: object) -> bool:
    return _is_number(value) and 0.0 <= value <= 1.0


#: Per field: the test its value must pass and the rest of the message when it does not.
_RULES: dict[str, tuple[Callable[[object], bool], str]] = {
    "seed": (_int_at_least(0), "must be an int >= 0"),
    "time_limit": (_positive(finite=False), "must be a number of seconds > 0"),
    "clock": (lambda value: value in CLOCKS, f"must be one of {', '.join(CLOCKS)}"),
    "max_iterations": (_int_at_least(1), "must be an int >= 1"),
    "controls_per_extension": (_int_at_least(1), "must be an int >= 1"),
    "goal_bias": (_fraction, "must be a fraction in [0, 1]"),
    "step_length": (
        lambda value: value is None or _positive(finite=True)(value),
        "must be None or a finite length in mm > 0",
    ),
    "order": (lambda value: value in ORDERS, f"must be one of {', '.join(ORDERS)}"),
    "attempts": (_int_at_least(1), "must be an int >= 1"),
    "blocked_iterations": (_int_at_least(1), "must be an int >= 1"),
    "connect_steps": (_int_at_least(1), "must be an int >= 1"),
    "first_run": (_int_at_least(1), "must be an int >= 1"),
    "goal_candidates": (_int_at_least(1), "must be an int >= 1"),
    "domain_radius": (_positive(finite=False), "must be a length in mm > 0"),
    "lookahead": (_positive(finite=True), "must be a finite length in mm > 0"),
    "twist_aware": (lambda value: isinstance(value, bool), "must be a bool"),
    "twist_tolerance": (_finite_at_least_zero, "must be a finite length in mm >= 0"),
    "restart_iterations": (_int_at_least(0), "must be an int >= 0"),
    "restart_growth": (_int_at_least(1), "must be an int >= 1"),
    "prefilter_min_nodes": (_int_at_least(1), "must be an int >= 1"),
    "prefilter_neighbours": (_int_at_least(1), "must be an int >= 1"),
    "prefilter_rebuild": (_int_at_least(1), "must be an int >= 1"),
    "prefilter_backoff": (_int_at_least(0), "must be an int >= 0"),
    "initial_capacity": (_int_at_least(1), "must be an int >= 1"),
    "batch_size": (_int_at_least(1), "must be an int >= 1"),
    "first_batch_size": (_int_at_least(1), "must be an int >= 1"),
    "bridge_pairs": (_int_at_least(0), "must be an int >= 0"),
    "bridge_scale": (_positive(finite=True), "must be a finite length in mm > 0"),
    "max_empty_batches": (_int_at_least(1), "must be an int >= 1"),
    "zero_probability": (_fraction, "must be a probability in [0, 1]"),
    "steer_probability": (_fraction, "must be a probability in [0, 1]"),
    "twist_hysteresis": (_finite_at_least_zero, "must be a finite angle in rad >= 0"),
    "passage_bias": (_fraction, "must be a fraction in [0, 1]"),
    "passage_after": (_int_at_least(0), "must be an int >= 0"),
    "passage_points": (_int_at_least(1), "must be an int >= 1"),
    "passage_lead": (_positive(finite=True), "must be a finite length in mm > 0"),
    "passage_lookahead": (_positive(finite=True), "must be a finite length in mm > 0"),
}
