"""Whether a scenario's channels can be printed: the walls its geometry allows.

The printing profile (``FORMATS.md``, "Printing"; :class:`ribbonplan.schema.Printing`) names
the catheter, the lumen cut for it and the least printable wall. Before anything is planned,
the scenario's numbers bound the thinnest walls any plan of it can have (mm):

* between neighbouring channels of a ribbon: ``pitch - lumen``;
* between two ribbons (at least ``clearance`` apart): ``clearance + thickness - lumen``;
* between a lumen and the implant's outer surface: ``clearance + (thickness - lumen) / 2``.

When one is below ``min_wall`` no plan of the scenario prints reliably. The export measures
the walls it made (:mod:`ribbonplan.exporters.walls`). Lengths are millimetres.
"""

from __future__ import annotations

from pydantic import ValidationError

from ribbonplan.schema import Printing, Scenario

__all__ = ["printability_problems", "profile_with"]


def profile_with(
    profile: Printing,
    catheter: float | None = None,
    lumen: float | None = None,
    min_wall: float | None = None,
) -> Printing:
    """``profile`` with the values given (mm) replaced, checked as the scenario's are.

    Raises:
        ValueError: a value is not a positive finite length, or the lumen is narrower than
            the catheter (naming the catheter when only it is given, else the lumen).
    """
    changes = {"catheter": catheter, "lumen": lumen, "min_wall": min_wall}
    values = {**profile.model_dump(), **{k: v for k, v in changes.items() if v is not None}}
    try:
        return Printing(**values)
    except ValidationError as error:
        first = error.errors()[0]
        blamed = "catheter" if catheter is not None and lumen is None else "lumen"
        where = ".".join(str(part) for part in first["loc"]) or blamed
        message = first["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
        if first["loc"]:  # a bound on one value, else the catheter-lumen check
            message = f"{message} mm, got {first['input']!r}"
        raise ValueError(f"{where}: {message}") from None


def printability_problems(scenario: Scenario, profile: Printing | None = None) -> list[str]:
    """One line per wall the scenario's geometry makes thinner than ``min_wall`` (the
    scenario's own profile unless ``profile`` is given), naming the numbers; empty when the
    scenario can be printed."""
    printing = profile or scenario.printing
    pitch, thickness = scenario.channel.pitch, scenario.channel.thickness
    clearance, lumen, least = scenario.clearance, printing.lumen, printing.min_wall
    walls = []
    if any(ribbon.channels > 1 for ribbon in scenario.ribbons):
        walls.append(
            (
                "between the channels of a ribbon",
                f"pitch {pitch:g} - lumen {lumen:g}",
                pitch - lumen,
            )
        )
    if len(scenario.ribbons) > 1:
        walls.append(
            (
                "between ribbons",
                f"clearance {clearance:g} + thickness {thickness:g} - lumen {lumen:g}",
                clearance + thickness - lumen,
            )
        )
    walls.append(
        (
            "to the outer surface",
            f"clearance {clearance:g} + (thickness {thickness:g} - lumen {lumen:g}) / 2",
            clearance + (thickness - lumen) / 2,
        )
    )
    return [
        f"the wall {where} is at most {formula} = {wall:.3g} mm, less than min_wall {least:g} mm"
        for where, formula, wall in walls
        if wall < least
    ]
