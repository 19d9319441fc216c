"""Load and validate scenario files (``ribbonplan/scenario-1``, YAML or JSON).

:func:`load_scenario` reads a file (or a built-in scenario by name), validates it field by
field with pydantic, builds every shape's geometry and checks what needs geometry: the entry
region lies on the implant boundary, and every ribbon's dwell segment (with its start
cross-section) lies inside the implant, clear of the wall, of every obstacle and of every other
ribbon's dwell segment. Any problem raises :class:`~ribbonplan.errors.ScenarioError` naming
the field. Lengths are millimetres, angles radians.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from pydantic import ValidationError

from ribbonplan.errors import ScenarioError, WorkLimitError
from ribbonplan.geometry.collision import (
    ConvexPieces,
    boundary_clearance,
    distances_to_solid,
    min_distance_between,
)
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.ribbon import RibbonSpec, dwell_vertices
from ribbonplan.geometry.shapes import build_shape, union_meshes
from ribbonplan.io.builtin import builtin_path, builtin_scenarios
from ribbonplan.kinematics import pose_from_frame
from ribbonplan.limits import MAX_TEXT_BYTES
from ribbonplan.problem import Problem
from ribbonplan.reading import check_values, parse_text, read_data
from ribbonplan.schema import Scenario
from ribbonplan.tolerances import ENTRY_ON_BOUNDARY_TOLERANCE, verifier_floor


def resolve_scenario_path(source: str | Path) -> Path:
    """The file behind ``source``: a path, or the name of a built-in scenario.

    Raises:
        ScenarioError: when neither exists.
    """
    path = Path(source)
    name = str(source).removesuffix(".yaml")
    if path.is_file():
        return path
    if name in builtin_scenarios():
        return builtin_path(name)
    if path.exists() or path.is_symlink():
        return path  # a folder, a device, a symlink loop: read_scenario_file says which
    raise ScenarioError(
        "",
        f"no scenario file {str(source)!r} and no built-in scenario of that name "
        f"(built-in: {', '.join(builtin_scenarios())})",
    )


def read_scenario_file(path: Path) -> dict[str, Any]:
    """Parse a YAML or JSON scenario file into plain data through the guarded read path
    (:func:`ribbonplan.reading.read_data`: size, encoding, nesting, finite numbers of sane
    magnitude); no validation of the fields."""
    return _mapping(read_data(path, ScenarioError), str(path))


def load_scenario_text(text: str, path: str | Path) -> Problem:
    """Load the YAML scenario ``text`` that is to be written to ``path`` (which is not read
    and need not exist yet) as :func:`load_scenario` would load that file: the same checks,
    relative mesh paths from ``path``'s folder, ``path`` as the problem's source. So a command
    can check a scenario it derives before it writes anything.

    Raises:
        ScenarioError: naming the field and the problem (not the file: it is not written).
        WorkLimitError: the text is longer than a scenario file may be.
    """
    path = Path(path)
    size = len(text.encode("utf-8"))
    if size > MAX_TEXT_BYTES:
        raise WorkLimitError(
            "ribbons",
            f"the scenario would be {size} bytes, more than the {MAX_TEXT_BYTES} bytes a "
            "scenario file may have",
        )
    data = parse_text(text, "yaml", ScenarioError, "")
    check_values(data, ScenarioError)
    return build_problem(parse_scenario(_mapping(data, None)), path)


def _mapping(data: Any, name: str | None) -> dict[str, Any]:
    """``data`` when it is a mapping (of scenario fields), else a :class:`ScenarioError`
    naming the file ``name``."""
    if not isinstance(data, dict):
        raise ScenarioError("", "must hold a mapping of scenario fields", name)
    return data


def parse_scenario(data: dict[str, Any]) -> Scenario:
    """Validate plain scenario data; the first problem becomes a one-line ScenarioError."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        raise ScenarioError(_field_path(first["loc"], data), _problem_text(first)) from None


def load_scenario(source: str | Path, channels: int | None = None) -> Problem:
    """Load, validate and build a scenario from a file path or a built-in name.

    Args:
        source: path of a ``.yaml``/``.yml``/``.json`` file, or a built-in scenario's name.
        channels: if given, replaces every ribbon's channel count before validation.

    Raises:
        ScenarioError: naming the field and the problem.
    """
    path = resolve_scenario_path(source)
    data = read_scenario_file(path)
    if channels is not None:
        if channels < 1:
            raise ScenarioError("channels", f"must be at least 1, got {channels}")
        for ribbon in data.get("ribbons") or []:
            if isinstance(ribbon, dict):
                ribbon["channels"] = channels
    try:
        return build_problem(parse_scenario(data), path)
    except (ScenarioError, WorkLimitError) as error:  # a work limit a field of it passes
        raise error.in_file(path) from None


def scenario_files(problem: Problem) -> tuple[Path, ...]:
    """The files a loaded scenario was read from: the scenario file (when it came from one)
    and every mesh file its shapes name."""
    base = mesh_folder(problem.source)
    scenario = problem.scenario
    shapes = [scenario.implant, *scenario.obstacles, *scenario.tumors]
    shapes += [organ.shape for organ in scenario.organs]
    meshes = [base / path for shape in shapes for path in _mesh_paths(shape)]
    return tuple([problem.source] if problem.source is not None else []) + tuple(meshes)


def _mesh_paths(shape) -> list[str]:
    if shape.kind == "mesh":
        return [shape.mesh.path]
    if shape.kind == "union":
        return [path for part in shape.union for path in _mesh_paths(part)]
    return []


def mesh_folder(path: Path | None) -> Path:
    """The folder that relative mesh paths of the scenario file at ``path`` are read from: the
    file's own folder, or the working directory for a scenario built in memory (None)."""
    return path.parent if path is not None else Path.cwd()


def build_problem(scenario: Scenario, path: Path | None) -> Problem:
    """Build the geometry of a validated scenario and check it (see module docstring)."""
    base_dir = mesh_folder(path)
    implant = build_shape(scenario.implant, "implant", base_dir)
    entry = EntryRegion.from_model(scenario.entry)
    _check_entry_on_boundary(entry, implant.mesh)
    depth = float(np.linalg.norm(implant.mesh.extents))
    extended = union_meshes([implant.mesh, entry.prism_mesh(depth)])
    problem = Problem(
        name=scenario.name,
        source=path,
        scenario=scenario,
        implant=implant,
        extended_implant=extended,
        entry=entry,
        obstacles=tuple(
            build_shape(s, f"obstacles[{i}]", base_dir) for i, s in enumerate(scenario.obstacles)
        ),
        tumors=tuple(
            build_shape(s, f"tumors[{i}]", base_dir) for i, s in enumerate(scenario.tumors)
        ),
        ribbons=tuple(_ribbon_spec(scenario, ribbon) for ribbon in scenario.ribbons),
    )
    _check_dwell_segments(problem)
    return problem


def _ribbon_spec(scenario: Scenario, ribbon) -> RibbonSpec:
    start = ribbon.start
    return RibbonSpec(
        name=ribbon.name,
        channels=ribbon.channels,
        width=ribbon.channels * scenario.channel.pitch,
        thickness=scenario.channel.thickness,
        start=pose_from_frame(
            np.asarray(start.position, float),
            np.asarray(start.tangent, float),
            np.asarray(start.binormal, float),
        ),
        dwell_length=ribbon.dwell_length,
    )


def _check_entry_on_boundary(entry: EntryRegion, implant: trimesh.Trimesh) -> None:
    points = entry.sample_points()
    distance = entry.surface_distance(implant, points, ENTRY_ON_BOUNDARY_TOLERANCE)
    worst = int(np.argmax(distance))
    if distance[worst] > ENTRY_ON_BOUNDARY_TOLERANCE:
        exact = abs(trimesh.proximity.signed_distance(implant, points[worst : worst + 1])[0])
        raise ScenarioError(
            f"entry.{entry.kind}",
            f"does not lie on the implant boundary: point {np.round(points[worst], 3).tolist()} "
            f"is {exact:.3g} mm from it",
        )
    probe = entry.center - entry.normal * min(1.0, _entry_extent(entry) / 4)
    if not implant.contains(probe[None])[0]:
        raise ScenarioError(
            f"entry.{entry.kind}.normal",
            "must point out of the implant (the point just inside the entry region, against "
            "the normal, is outside it; if the normal is right, the implant's surface may "
            "intersect itself)",
        )


def _entry_extent(entry: EntryRegion) -> float:
    return entry.radius if entry.kind == "disk" else float(np.min(entry.half_size))


def _check_dwell_segments(problem: Problem) -> None:
    """Every dwell segment inside the implant, clear of the wall, obstacles and each other."""
    if not problem.ribbons:
        return
    vertices = np.stack([dwell_vertices(ribbon) for ribbon in problem.ribbons])
    pieces = ConvexPieces(vertices)
    single = [ConvexPieces(piece[None]) for piece in vertices]
    wall = boundary_clearance(pieces, problem.extended_implant, problem.wall)
    need = verifier_floor(problem.clearance)
    for i, ribbon in enumerate(problem.ribbons):
        where = f"ribbons[{i}] ({ribbon.name}).start"
        if wall.distance[i] < 0:
            raise ScenarioError(
                where, "the start cross-section or dwell segment is outside the implant"
            )
        if wall.distance[i] < need:
            raise ScenarioError(
                where,
                f"the dwell segment is {wall.distance[i]:.3f} mm from the implant wall, "
                f"less than the clearance {problem.clearance}",
            )
    for obstacle in problem.obstacles:
        for solid in obstacle.solids:
            hit = distances_to_solid(pieces, solid, cutoff=problem.clearance).distance
            for i in np.flatnonzero(hit < need):
                ribbon = problem.ribbons[i]
                state = "inside" if hit[i] < 0 else f"{hit[i]:.3f} mm from"
                raise ScenarioError(
                    f"ribbons[{i}] ({ribbon.name}).start",
                    f"the dwell segment is {state} {obstacle.label} "
                    f"(clearance {problem.clearance})",
                )
    for i in range(len(problem.ribbons)):
        for j in range(i + 1, len(problem.ribbons)):
            gap = min_distance_between(single[i], single[j]).distance[0]
            if gap < need:
                first, second = problem.ribbons[i].name, problem.ribbons[j].name
                state = "overlaps" if gap <= 0 else f"is {gap:.3f} mm from"
                raise ScenarioError(
                    f"ribbons[{j}] ({second}).start",
                    f"the dwell segment {state} that of ribbons[{i}] ({first}) "
                    f"(clearance {problem.clearance})",
                )


def _field_path(location: tuple, data: Any) -> str:
    """Dotted field path like ``ribbons[1] (r2).start.binormal`` from a pydantic location."""
    parts: list[str] = []
    node = data
    for key in location:
        if isinstance(key, int):
            parts[-1:] = [f"{parts[-1] if parts else ''}[{key}]"]
            node = node[key] if isinstance(node, list) and key < len(node) else None
            if isinstance(node, dict) and isinstance(node.get("name"), str) and parts:
                parts[-1] += f" ({node['name']})"
        else:
            parts.append(str(key))
            node = node.get(key) if isinstance(node, dict) else None
    return ".".join(parts)


def _problem_text(error: dict) -> str:
    kind, message = error["type"], error["msg"]
    if kind == "extra_forbidden":
        return "unknown field"
    if kind == "missing":
        return "missing field"
    if kind == "literal_error":
        return (
            f"{message.removeprefix('Input should be ').lower()} expected, got {error['input']!r}"
        )
    if kind in ("finite_number", "float_parsing") or "finite" in message:
        return f"must be a finite number, got {error.get('input')!r}"
    if kind in ("float_type", "int_type"):
        return f"must be a number, got {error.get('input')!r}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return f"{message.replace('Input should be', 'must be')}, got {error.get('input')!r}"
    message = message.removeprefix("Value error, ")
    return message.replace("Input should be", "must be").replace("List should have", "must have")
