"""What the tests and benchmarks share: hand-built plans (arcs followed by straight runs to the
entry plane) and the brute-force tumour grid that the fast one must reproduce.

Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable

import numpy as np
import trimesh

from ribbonplan.geometry.ribbon import RibbonSpec
from ribbonplan.kinematics import integrate
from ribbonplan.plans import Plan, RibbonPlan, solved_ribbon
from ribbonplan.problem import Problem

DELTA = 1.0


def straight_steps(length: float, max_step: float, twist_rate: float = 0.0) -> np.ndarray:
    """(n, 3) equal steps ``(s, 0, s * twist_rate)`` covering ``length`` mm."""
    count = max(1, math.ceil(length / max_step - 1e-12))
    step = length / count
    return np.tile([step, 0.0, step * twist_rate], (count, 1))


def steps_to_entry(
    problem: Problem,
    spec: RibbonSpec,
    turn: float = 0.0,
    kappa: float = 0.05,
    twist_rate: float = 0.0,
) -> np.ndarray:
    """An arc turning by ``turn`` rad about the binormal at curvature ``kappa``, then a straight
    run that ends exactly on the entry plane (optionally twisting at ``twist_rate`` rad/mm)."""
    max_step = problem.limits.max_step
    arc = np.zeros((0, 3))
    if turn:
        arc_length = abs(turn) / kappa
        arc = straight_steps(arc_length, max_step)
        arc[:, 1] = np.sign(turn) * kappa * arc[:, 0]
    end_of_arc = integrate(spec.start, arc)[-1]
    height = problem.entry.plane_offset(end_of_arc[:3, 3])
    rate = end_of_arc[:3, 0] @ problem.entry.normal
    return np.vstack([arc, straight_steps(-height / rate, max_step, twist_rate)])


def ribbon_plan(spec: RibbonSpec, steps: np.ndarray) -> RibbonPlan:
    """A solved :class:`RibbonPlan` integrated from ``steps``."""
    return solved_ribbon(spec, integrate(spec.start, steps), steps)


def plan_of(problem: Problem, steps_per_ribbon: list[np.ndarray]) -> Plan:
    """A plan of every ribbon of ``problem`` from its steps."""
    ribbons = tuple(
        ribbon_plan(spec, steps)
        for spec, steps in zip(problem.ribbons, steps_per_ribbon, strict=True)
    )
    return Plan(problem.name, DELTA, ribbons)


def implant_fig8_plan(problem: Problem) -> Plan:
    """A valid plan of ``implant-fig8``: each ribbon turns straight down, then runs to the base."""
    steps = []
    for spec in problem.ribbons:
        tangent, normal = spec.start[:3, 0], spec.start[:3, 1]
        # Turn about the binormal until the tangent points straight down (-z).
        down = np.array([0.0, 0.0, -1.0])
        turn = math.atan2(normal @ down, tangent @ down)
        steps.append(steps_to_entry(problem, spec, turn=turn, kappa=0.09))
    return plan_of(problem, steps)


def brute_force_tumour_points(
    problem: Problem, contains: Callable[[trimesh.Trimesh, np.ndarray], np.ndarray] | None = None
) -> np.ndarray:
    """The former ``tumour_points``: ``mesh.contains`` on every grid point of each tumour's
    bounding box, then ``np.unique`` (the reference the fast version must reproduce); another
    ``contains(mesh, points)`` may replace ``mesh.contains``."""
    spacing = problem.coverage_grid
    found = []
    for tumour in problem.tumors:
        low = np.ceil(tumour.mesh.bounds[0] / spacing)
        high = np.floor(tumour.mesh.bounds[1] / spacing)
        axes = [np.arange(a, b + 1) * spacing for a, b in zip(low, high, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        inside = tumour.mesh.contains(grid) if contains is None else contains(tumour.mesh, grid)
        found.append(grid[inside])
    if not found:
        return np.zeros((0, 3))
    return np.unique(np.vstack(found), axis=0)


# ------------------------------------------------------------------ hostile inputs (fuzzing)

#: Values a mutation may put anywhere in a scenario or plan: wrong types, non-finite and huge
#: numbers, odd strings, empty and deep containers.
HOSTILE_VALUES = (
    None,
    True,
    False,
    0,
    -1,
    1,
    2**64,
    -(10**30),
    0.0,
    -0.0,
    1e-300,
    1e308,
    -1e308,
    float("nan"),
    float("inf"),
    float("-inf"),
    "",
    "0.5",
    "nan",
    "x" * 1000,
    "r1\nline",
    "\u202e\u0000",
    [],
    {},
    [[[[[]]]]],
    {"box": None},
    [1, 2],
    [1.0, 2.0, 3.0, 4.0],
)


def _nodes(data: object, path: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) into ``data``, the root's ``()`` first."""
    found = [path]
    if isinstance(data, dict):
        for key, value in data.items():
            found += _nodes(value, (*path, key))
    elif isinstance(data, list):
        for index, value in enumerate(data):
            found += _nodes(value, (*path, index))
    return found


def _random_value(rng, like: object) -> object:
    """A hostile value, or a near miss of ``like`` (a scaled number, its string, a neighbour
    of an integer)."""
    finite = isinstance(like, int | float) and not isinstance(like, bool) and math.isfinite(like)
    if not finite or rng.random() < 0.5:
        return copy.deepcopy(rng.choice(HOSTILE_VALUES))  # a later mutation may change it
    choice = rng.randrange(4)
    if choice == 0:
        return like * 10.0 ** rng.randint(-12, 12)
    if choice == 1:
        return str(like)
    if choice == 2:
        return -like
    return int(like) + rng.randint(-2, 2)


def mutate_data(data: object, rng) -> object:
    """A copy of JSON-like ``data`` with one to three random mutations (``rng``: a
    :class:`random.Random`): a value replaced, a key deleted or added, a list item duplicated
    or dropped, a value wrapped in deep nesting."""
    data = copy.deepcopy(data)
    for _ in range(rng.randint(1, 3)):
        path = rng.choice(_nodes(data))
        if not path:
            continue
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        key, value = path[-1], parent[path[-1]]
        action = rng.randrange(6)
        if action == 0 and isinstance(parent, dict):
            del parent[key]
        elif action == 1 and isinstance(parent, dict):
            parent[f"unknown_{rng.randrange(100)}"] = copy.deepcopy(rng.choice(HOSTILE_VALUES))
        elif action == 2 and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(value))
        elif action == 3 and isinstance(parent, list):
            del parent[key]
        elif action == 4:
            wrapped = value
            for _ in range(rng.choice((2, 40, 200))):
                wrapped = [wrapped]
            parent[key] = wrapped
        else:
            parent[key] = _random_value(rng, value)
    return data


def mutate_bytes(text: bytes, rng) -> bytes:
    """``text`` with one random byte-level damage: truncated, a range deleted or repeated,
    random bytes inserted (often not UTF-8), or a byte-order mark put in front."""
    if not text:
        return bytes(rng.randrange(256) for _ in range(8))
    at = rng.randrange(len(text))
    action = rng.randrange(5)
    if action == 0:
        return text[:at]
    if action == 1:
        return text[:at] + text[at + rng.randint(1, 64) :]
    if action == 2:
        return text[:at] + text[at : at + rng.randint(1, 64)] * rng.randint(2, 50) + text[at:]
    if action == 3:
        noise = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        return text[:at] + noise + text[at:]
    return rng.choice((b"\xff\xfe", b"\xfe\xff", b"\xef\xbb\xbf")) + text


def mutated_file_bytes(data: object, suffix: str, rng) -> bytes:
    """The bytes of a mutated input file: :func:`mutate_data` of ``data`` written as JSON
    (``suffix`` ``.json``) or YAML, and in 3 of 10 cases damaged by :func:`mutate_bytes`. A
    mutation nested too deeply for the writers becomes a document of 5000 nested lists."""
    import json

    import yaml

    mutated = mutate_data(data, rng)
    try:
        text = json.dumps(mutated) if suffix == ".json" else yaml.safe_dump(mutated)
    except RecursionError:
        text = "[" * 5000 + "]" * 5000
    raw = text.encode("utf-8")
    return mutate_bytes(raw, rng) if rng.random() < 0.3 else raw
