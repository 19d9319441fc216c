"""3D Slicer markups (``*.mrk.json``, Slicer's markups JSON schema v1.0.3).

Scenario coordinates are written unchanged as Slicer RAS coordinates in millimetres
(``"coordinateSystem": "RAS"``, ``"coordinateUnits": "mm"``): a scenario drawn in the image's
RAS frame lines up with the patient's images. Every channel becomes a ``Curve`` named by its
number and label (``ch07 (t2a[3])``, file ``ch07-t2a.mrk.json``) whose control points run from
the tip to where the channel crosses the entry plane, with the channel's length
(:attr:`~.channels.Channel.length`, entry face to tip, the length of ``channels.csv``) as its
``length`` measurement; all dwell points go into one ``Fiducial`` (point list) markup, labelled
``ch07-1``, ``ch07-2``, ... (channel number, then dwell index from the tip).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ribbonplan.channels import LENGTH_DEFINITION, Channel
from ribbonplan.io.files import file_stem

MARKUPS_SCHEMA = (
    "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/"
    "Resources/Schema/markups-schema-v1.0.3.json#"
)

#: Largest distance (mm) between a curve's control points.
CURVE_POINT_SPACING = 2.0

DWELL_POINTS_FILE = "dwell_points.mrk.json"


def _control_point(index: int, label: str, position: np.ndarray, description: str = ""):
    return {
        "id": str(index + 1),
        "label": label,
        "description": description,
        "associatedNodeID": "",
        "position": [round(float(x), 6) for x in position],
        "selected": True,
        "locked": True,
        "visibility": True,
        "positionStatus": "defined",
    }


def _markup(kind: str, name: str, points: list[dict], color: tuple[float, float, float]):
    return {
        "@schema": MARKUPS_SCHEMA,
        "markups": [
            {
                "type": kind,
                "name": name,
                "coordinateSystem": "RAS",
                "coordinateUnits": "mm",
                "locked": True,
                "fixedNumberOfControlPoints": False,
                "labelFormat": "%N-%d",
                "lastUsedControlPointNumber": len(points),
                "controlPoints": points,
                "measurements": [],
                "display": {
                    "visibility": True,
                    "opacity": 1.0,
                    "color": list(color),
                    "selectedColor": list(color),
                    "pointLabelsVisibility": kind == "Fiducial",
                    "glyphType": "Sphere3D",
                    "glyphSize": 1.5,
                    "useGlyphScale": False,
                    "lineThickness": 0.2,
                },
            }
        ],
    }


def curve_points(channel: Channel, spacing: float = CURVE_POINT_SPACING) -> np.ndarray:
    """(n, 3) control points (mm) of a channel's curve: its centre line from the tip to the
    entry-plane crossing, resampled at most ``spacing`` mm apart along the arc."""
    points = channel.points
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    count = max(2, int(np.ceil(channel.length / spacing)) + 1)
    at = np.linspace(0.0, channel.length, count)
    return np.stack([np.interp(at, arc, points[:, axis]) for axis in range(3)], axis=1)


def channel_markup(channel: Channel, color: tuple[float, float, float]) -> dict[str, Any]:
    """The Curve markup of one channel (tip first, entry last), named ``ch07 (t2a[3])``, with
    the channel's length (mm, :attr:`~.channels.Channel.length`) as its measurement."""
    points = curve_points(channel)
    labels = [f"{channel.name} tip", *[""] * (len(points) - 2), f"{channel.name} entry"]
    rows = [
        _control_point(i, label, point)
        for i, (label, point) in enumerate(zip(labels, points, strict=True))
    ]
    markup = _markup("Curve", channel.title, rows, color)
    markup["markups"][0]["measurements"] = [
        {
            "name": "length",
            "enabled": True,
            "value": channel.length,
            "units": "mm",
            "description": f"length: {LENGTH_DEFINITION}",
        }
    ]
    return markup


def dwell_markup(channels: list[Channel]) -> dict[str, Any]:
    """The Fiducial markup of every channel's dwell points, labelled ``ch07-j`` (channel
    number, dwell index j = 1, 2, ... from the tip), each described with the channel's label
    and the dwell point's distance from the tip (mm)."""
    rows = []
    for channel in channels:
        for j, distance in enumerate(channel.dwell_from_tip):
            label = f"{channel.name}-{j + 1}"
            description = f"{channel.title} dwell point {j + 1}, {distance:.2f} mm from the tip"
            rows.append(_control_point(len(rows), label, channel.dwell_points[j], description))
    return _markup("Fiducial", "dwell points", rows, (1.0, 0.85, 0.1))


def channel_file_name(channel: Channel) -> str:
    """File name of a channel's curve, e.g. ``ch07-t2a.mrk.json`` (channel number, ribbon name
    as :func:`~ribbonplan.io.files.file_stem` makes it a file name)."""
    return f"{channel.name}-{file_stem(channel.ribbon)}.mrk.json"


def write_markups(
    channels: list[Channel], colors: dict[str, tuple[float, float, float]], folder: Path
) -> list[Path]:
    """Write one curve per channel and the dwell point list into ``folder``; their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for channel in channels:
        path = folder / channel_file_name(channel)  # unique: the numbers are
        path.write_text(json.dumps(channel_markup(channel, colors[channel.ribbon]), indent=1))
        written.append(path)
    path = folder / DWELL_POINTS_FILE
    path.write_text(json.dumps(dwell_markup(channels), indent=1))
    return [*written, path]
