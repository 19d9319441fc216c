"""``channels.csv``: one row per channel, for loading catheters and for the afterloader.

Lengths come from :class:`~.channels.Channel` (see :mod:`.channels`, "Lengths"), the same that
the viewer and the 3D Slicer curves show. Columns (lengths and coordinates in mm, scenario
coordinates; numbers with 4 decimals), in this order:

- ``number``: the channel's number 1..N, as on the print and in every output (ribbon by ribbon
  in the plan's order, each ribbon's channels in index order);
- ``ribbon``, ``channel_in_ribbon``, ``label``: the ribbon's name, the channel's index in it
  (0-based, along the ribbon's binormal) and both as ``ribbon[index]``;
- ``length_mm``: *the* channel length, the centre line's arc length from the entry face (the
  entry-plane crossing) to the tip;
- ``transfer_tube_mm``: the transfer tube length given (``transfer_tube``; 0: not given), the
  source's path from the afterloader's reference point to the entry face;
- ``inner_length_mm``: ``transfer_tube_mm + length_mm``, from the afterloader to the tip
  (DICOM Channel Inner Length, 300A,0272);
- ``effective_length_mm``: ``inner_length_mm - first_dwell_from_tip_mm``, from the afterloader
  to the centre of the distal-most dwell position (DICOM Channel Effective Length, 300A,0271);
- ``first_dwell_from_tip_mm``: distance along the centre line from the tip to the first dwell
  point;
- ``dwell_step_mm``: distance between neighbouring dwell points (0 for a single one);
- ``dwell_count``: number of dwell points;
- ``dwell_from_tip_mm``: each dwell point's distance from the tip along the centre line, tip
  first, separated by ``;``;
- ``entry_x``, ``entry_y``, ``entry_z``: where the centre line crosses the entry plane;
- ``tip_x``, ``tip_y``, ``tip_z``: the tip, the far end of the dwell segment;
- ``dwell_points``: the dwell points, tip first, as ``x y z`` triples separated by ``;``.
"""

from __future__ import annotations

import csv
from pathlib import Path

from ribbonplan.channels import Channel, check_transfer_tube

COLUMNS = (
    "number",
    "ribbon",
    "channel_in_ribbon",
    "label",
    "length_mm",
    "transfer_tube_mm",
    "inner_length_mm",
    "effective_length_mm",
    "first_dwell_from_tip_mm",
    "dwell_step_mm",
    "dwell_count",
    "dwell_from_tip_mm",
    "entry_x",
    "entry_y",
    "entry_z",
    "tip_x",
    "tip_y",
    "tip_z",
    "dwell_points",
)


def _mm(value: float) -> str:
    """A length or coordinate (mm) with 4 decimals."""
    return f"{value:.4f}"


def channel_row(channel: Channel, transfer_tube: float = 0.0) -> dict[str, str]:
    """One row of ``channels.csv``, keyed by :data:`COLUMNS`; ``transfer_tube`` in mm."""
    dwell = ";".join(" ".join(_mm(x) for x in point) for point in channel.dwell_points)
    return {
        "number": str(channel.number),
        "ribbon": channel.ribbon,
        "channel_in_ribbon": str(channel.index),
        "label": channel.label,
        "length_mm": _mm(channel.length),
        "transfer_tube_mm": _mm(transfer_tube),
        "inner_length_mm": _mm(channel.inner_length(transfer_tube)),
        "effective_length_mm": _mm(channel.effective_length(transfer_tube)),
        "first_dwell_from_tip_mm": _mm(channel.first_dwell_from_tip),
        "dwell_step_mm": _mm(channel.dwell_step),
        "dwell_count": str(len(channel.dwell_points)),
        "dwell_from_tip_mm": ";".join(_mm(x) for x in channel.dwell_from_tip),
        **{f"entry_{a}": _mm(x) for a, x in zip("xyz", channel.entry, strict=True)},
        **{f"tip_{a}": _mm(x) for a, x in zip("xyz", channel.tip, strict=True)},
        "dwell_points": dwell,
    }


def channel_rows(channels: list[Channel], transfer_tube: float = 0.0) -> list[dict[str, str]]:
    """The rows of ``channels.csv``, one per channel, keyed by :data:`COLUMNS`.

    Raises:
        InputError: naming ``transfer_tube``, unless ``transfer_tube`` (mm) is finite, >= 0.
    """
    transfer_tube = check_transfer_tube(transfer_tube)
    return [channel_row(channel, transfer_tube) for channel in channels]


def write_channel_table(channels: list[Channel], path: Path, transfer_tube: float = 0.0) -> Path:
    """Write ``channels.csv`` (header and one row per channel) to ``path``; ``transfer_tube``
    (mm, 0: not given) is added to every channel's inner and effective length.

    Raises:
        InputError: naming ``transfer_tube``, unless it is finite and >= 0 (nothing written).
    """
    rows = channel_rows(channels, transfer_tube)
    with path.open("w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return path
