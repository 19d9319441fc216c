"""The engraving of the channels' numbers and the orientation mark into the entry face: the
strokes :mod:`ribbonplan.exporters.labels` lays out, united in 2D, extruded into a cutter
and subtracted from the printed implant in one boolean (manifold3d). Lengths are
millimetres."""

from __future__ import annotations

import functools

import manifold3d
import numpy as np
import trimesh

from ribbonplan.channels import Channel
from ribbonplan.geometry.entry import EntryRegion
from ribbonplan.geometry.shapes import from_manifold, to_manifold

from .labels import ENGRAVING_DEPTH, LabelLayout, glyph_strokes, layout_labels, text_transform

#: How far (mm) the engraving's cutter reaches out past the entry face, so that no face of the
#: boolean lies in the face itself.
OVERSHOOT = 0.5


@functools.cache
def _glyph_section(text: str) -> manifold3d.CrossSection:
    """The strokes of ``text`` united in text coordinates, where the glyphs' coincident edges
    are exact (united after a rotation they would leave slivers 1e-8 mm wide)."""
    return manifold3d.CrossSection(list(glyph_strokes(text)), manifold3d.FillRule.Positive)


def engraving_section(layout: LabelLayout) -> manifold3d.CrossSection:
    """Every stroke of the numbers and the mark united in 2D (plane coordinates, mm); its
    ``area()`` (mm^2) times :data:`ENGRAVING_DEPTH` is the engraved volume."""
    sections = [
        _glyph_section(label.text).transform(
            text_transform(label.text, label.center, label.direction)
        )
        for label in layout.labels
    ]
    if layout.mark is not None:
        local = [part - layout.mark.corner for part in layout.mark.parts]
        mark = manifold3d.CrossSection(local, manifold3d.FillRule.Positive)
        sections.append(mark.translate(tuple(layout.mark.corner)))
    if not sections:
        return manifold3d.CrossSection()
    return manifold3d.CrossSection.compose(sections).simplify(1e-6)


def engraving_solid(
    layout: LabelLayout, entry: EntryRegion, section: manifold3d.CrossSection | None = None
) -> manifold3d.Manifold:
    """The cutter: the united strokes (``section``, :func:`engraving_section` of ``layout``
    when None) extruded from :data:`ENGRAVING_DEPTH` below the entry plane to
    :data:`OVERSHOOT` above it, in scenario coordinates (mm)."""
    section = engraving_section(layout) if section is None else section
    if section.is_empty():
        return manifold3d.Manifold()
    prism = manifold3d.Manifold.extrude(section, ENGRAVING_DEPTH + OVERSHOOT)
    offset = np.asarray(entry.center) - ENGRAVING_DEPTH * np.asarray(entry.normal)
    matrix = np.column_stack([entry.u, entry.v, entry.normal, offset])  # (3, 4), det +1
    return prism.transform(matrix)


def engrave_labels(
    printed: trimesh.Trimesh | manifold3d.Manifold,
    channels: list[Channel],
    entry: EntryRegion,
    lumen: float,
    layout: LabelLayout | None = None,
    strict: bool = False,
) -> trimesh.Trimesh:
    """The printed implant (mm) with every channel's number and the orientation mark engraved
    :data:`ENGRAVING_DEPTH` deep into the entry face, in one boolean.

    Args:
        printed: the implant with its channels (watertight).
        channels: the exported channels (their numbers are engraved).
        entry: the entry region.
        lumen: the lumen diameter D (mm).
        layout: the placement to engrave; :func:`layout_labels` of the above when None.
        strict: passed to :func:`layout_labels` when it is called here.

    Raises:
        InputError: with ``strict``, see :func:`layout_labels`.
        RuntimeError: if the result is not one watertight volume, or the volume removed is not
            the engraving's area times its depth (an engraving left the material: a bug or an
            entry face that is not flush with the entry plane).
    """
    if layout is None:
        layout = layout_labels(channels, entry, lumen, strict=strict)
    solid = to_manifold(printed) if isinstance(printed, trimesh.Trimesh) else printed
    section = engraving_section(layout)
    before = float(solid.volume())
    result = from_manifold(solid - engraving_solid(layout, entry, section))
    if not (result.is_watertight and result.is_volume):
        raise RuntimeError("the implant with its engraved labels is not a watertight volume")
    expected = float(section.area()) * ENGRAVING_DEPTH
    removed = before - float(result.volume)
    if abs(removed - expected) > 0.01 * expected + 1e-3:
        raise RuntimeError(
            f"the engraving removed {removed:.3f} mm^3 instead of {expected:.3f} mm^3: "
            "a label cuts into a lumen or runs off the implant"
        )
    return result
