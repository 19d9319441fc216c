"""The collision constraints of the stage-2 optimizer, linearised (TrajOpt-style).

:class:`CollisionTerm` keeps ``sd >= need`` for the near contacts that
:class:`~ribbonplan.planning.terms.collision_world.CollisionWorld` finds, one term per kind of
other object. Each contact's group holds its signed-distance gradient (both witness points
moving with their pieces as convex combinations of their supporting vertices) and one row
per piece vertex near the separating plane, so that a contact moving to another vertex, a
flat ribbon tilting on a wall and a wide ribbon touching a curved wall at two places are all
in the model. All lengths are mm, angles rad.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from ribbonplan.planning.terms.collision_world import CollisionWorld, Contacts
from ribbonplan.planning.terms.linearization import (
    Entries,
    Linearization,
    linearization_of,
    pose_gradient,
    sparse_entries,
)
from ribbonplan.planning.terms.variables import Iterate, Layout

__all__ = ["FACE_TOLERANCE", "CollisionTerm"]

#: Piece vertices this close (mm) to a contact's separating plane count as touching it.
FACE_TOLERANCE = 1e-6

_RECT = np.repeat([0, 1], 4)  # the pose (start 0, end 1) each piece vertex belongs to


class _Rows:
    """Collects (entries, constants, groups) blocks of a linearization."""

    def __init__(self) -> None:
        self.parts: list[Entries] = []
        self.constants: list[np.ndarray] = []
        self.groups: list[np.ndarray] = []
        self.count = 0

    def add(self, parts: list[Entries], constant: np.ndarray, group: np.ndarray) -> None:
        self.parts += parts
        self.constants.append(constant)
        self.groups.append(group)
        self.count += len(constant)

    def linearization(self, groups: int) -> Linearization:
        constant = np.concatenate(self.constants) if self.constants else np.zeros(0)
        group = np.concatenate(self.groups).astype(np.int64) if self.groups else np.zeros(0, int)
        return linearization_of(self.parts, constant, group, groups, False)


def _support_weights(vertices: np.ndarray, height: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(M, 8) convex weights of each piece's vertices (M, 8, 3) touching the separating
    plane (heights (M, 8) within ``FACE_TOLERANCE`` of the least) that give its witness point
    (M, 3): 1 for a vertex contact, else a small non-negative least-squares fit."""
    touching = height <= height.min(axis=1, initial=np.inf)[:, None] + FACE_TOLERANCE
    weight = touching.astype(float)
    for m in np.flatnonzero(touching.sum(axis=1) > 1):
        index = np.flatnonzero(touching[m])
        system = np.vstack([vertices[m, index].T, np.full(len(index), _AFFINE)])
        target = np.concatenate([point[m], [_AFFINE]])
        weight[m, index] = nnls(system, target)[0]
    return weight / np.maximum(weight.sum(axis=1, keepdims=True), 1e-300)


_AFFINE = 1e3  # weight of "the weights sum to 1" in the least-squares fit


def _touches_with_face(
    vertices: np.ndarray | None, point: np.ndarray, normal: np.ndarray
) -> np.ndarray:
    """(M,) whether objects with vertices (M, V, 3) touch their witness points (M, 3) with a
    face, seen along normals (M, 3) pointing away from them; True where unknown (None)."""
    if vertices is None:
        return np.ones(len(point), bool)
    height = np.einsum("mvk,mk->mv", point[:, None] - vertices, normal)
    height = np.where(np.isnan(height), np.inf, height)
    lowest = height.min(axis=1, initial=np.inf)[:, None]
    return np.count_nonzero(height <= lowest + FACE_TOLERANCE, axis=1) >= 3


def _contact_keys(found: Contacts) -> np.ndarray:
    """(M,) integer keys telling contacts apart (piece and other object)."""
    big = np.int64(1 << 20)
    return ((found.ribbon * big + found.piece) * 64 + found.other_ribbon + 1) * big + (
        found.other_piece + 1
    )


class CollisionTerm:
    """Inequalities ``need - sd <= 0`` for one kind of contact (:data:`COLLISION_KINDS`),
    one penalty group per contact that moves (a piece of an active ribbon on either side).

    The linearisation keeps the separating plane of each contact fixed and constrains every
    vertex v of the piece within ``window`` mm of that plane:
    ``need - n.(v + dv - q) <= 0`` with ``dv = dp + phi x (v - p)`` the motion of the pose
    (position p) that v belongs to, and q the witness point on the other object. Where the
    other object is a piece of a moving ribbon, q moves with it, split between its two
    poses by where q lies along the segment between their positions; the rows for that
    piece's own vertices are added symmetrically. At a unique closest vertex this is the
    gradient ``[n ; (v - p) x n]`` of the signed distance; at face or edge contacts (a ribbon
    lying flat against a wall) it is the max of the vertex models, which a single
    witness-point gradient would miss.
    """

    equality = False
    hard = False

    def __init__(self, kind: str, layout: Layout, world: CollisionWorld, window: float) -> None:
        """Contacts of ``kind`` in ``world`` for the active ribbons of ``layout``."""
        self.kind, self.layout, self.world, self.window = kind, layout, world, window
        self.name = f"collision: {kind}"
        self._active = np.array((*layout.active, False))  # index -1 is never active
        counts = np.array(layout.counts)
        self._pose_first = np.concatenate([[0], np.cumsum(counts + 1)[:-1]])
        self._piece_first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self._pose_base = np.concatenate(layout.pose_base)

    def _moving(self, iterate: Iterate) -> Contacts:
        found = self.world.contacts(iterate, self.kind)
        moving = self._active[found.ribbon] | self._active[found.other_ribbon]
        return found.take(moving)

    def value(self, iterate: Iterate) -> np.ndarray:
        """(M,) ``need - sd`` (mm) per moving contact."""
        found = self._moving(iterate)
        return found.need - found.distance

    def values_like(self, iterate: Iterate, like: Iterate) -> np.ndarray:
        """The exact values at ``iterate`` of the contacts that were moving at ``like``, in the
        order of ``value(like)``; ``nan`` for a contact no longer near."""
        old, new = self._moving(like), self._moving(iterate)
        old_keys, new_keys = _contact_keys(old), _contact_keys(new)
        values = np.full(len(old_keys), np.nan)
        if len(old_keys) and len(new_keys):
            order = np.argsort(new_keys)
            ranked = new_keys[order]
            where = np.minimum(np.searchsorted(ranked, old_keys), len(ranked) - 1)
            found = ranked[where] == old_keys
            pick = order[where[found]]
            values[found] = new.need[pick] - new.distance[pick]
        return values

    def convexify(self, iterate: Iterate) -> Linearization:
        """Witness and vertex rows of every moving contact, grouped per contact."""
        found = self._moving(iterate)
        positions = np.concatenate([poses[:, :3, 3] for poses in iterate.poses])
        vertices = self.world.pieces(iterate).pieces.vertices
        mirrored = Contacts(
            ribbon=found.other_ribbon,
            piece=found.other_piece,
            other_ribbon=found.ribbon,
            other_piece=found.piece,
            distance=found.distance,
            normal=-found.normal,
            point=found.other_point,
            other_point=found.point,
            need=found.need,
        )
        every = np.arange(len(found.need))
        pair = np.flatnonzero(found.other_ribbon >= 0)
        other_face = _touches_with_face(
            self.world.other_vertices(self.kind, iterate, found), found.other_point, found.normal
        )
        own_face = self._touches_with_face(positions, vertices, found)
        rows = _Rows()
        rows.add(*self._witness_rows(positions, vertices, found, mirrored))
        rows.add(
            *self._vertex_rows(positions, vertices, found, mirrored, every, rows.count, other_face)
        )
        rows.add(
            *self._vertex_rows(
                positions,
                vertices,
                mirrored.take(pair),
                found.take(pair),
                pair,
                rows.count,
                own_face[pair],
            )
        )
        if self.kind == "implant":
            rows.add(*self._corner_rows(iterate, positions, vertices, found, rows.count))
        return rows.linearization(len(found.need))

    def _side(self, positions: np.ndarray, all_vertices: np.ndarray, found: Contacts):
        """Per contact (M): the piece's vertices (M, 8, 3), their heights above the separating
        plane (M, 8), the first column of each vertex's pose (M, 8) and the vertices'
        offsets from their poses' positions (M, 8, 3)."""
        vertices = all_vertices[self._piece_first[found.ribbon] + found.piece]
        height = np.einsum("mvk,mk->mv", vertices - found.point[:, None], found.normal)
        pose = self._pose_first[found.ribbon][:, None] + found.piece[:, None] + _RECT
        return vertices, height, self._pose_base[pose], vertices - positions[pose]

    def _touches_with_face(self, positions, all_vertices, found: Contacts) -> np.ndarray:
        """(M,) whether each contact's piece touches with a face (3 or more vertices)."""
        _, height, _, _ = self._side(positions, all_vertices, found)
        lowest = height.min(axis=1, initial=np.inf)[:, None]
        return np.count_nonzero(height <= lowest + FACE_TOLERANCE, axis=1) >= 3

    def _motion_entries(
        self, positions, all_vertices, found: Contacts, row: np.ndarray, sign: float
    ) -> Entries:
        """Entries ``sign * n . dq`` for rows (M,): q the witness point on the contacts'
        pieces, moving as the convex combination of its supporting vertices."""
        vertices, height, base, lever = self._side(positions, all_vertices, found)
        weight = _support_weights(vertices, height, found.point)
        m, v = np.nonzero(weight > 0)
        block = sign * weight[m, v, None, None] * pose_gradient(found.normal[m], lever[m, v])
        return sparse_entries(row[m], base[m, v], block)

    def _witness_rows(self, positions, all_vertices, found: Contacts, mirrored: Contacts):
        """One row per contact: ``need - sd - n.(dp - dq)``, the signed distance's gradient
        with both witness points moving with their pieces (q only for ribbon pieces)."""
        row = np.arange(len(found.need))
        parts = [self._motion_entries(positions, all_vertices, found, row, -1.0)]
        pair = np.flatnonzero(found.other_ribbon >= 0)
        # the mirrored normal is -n: -(-n).dq = +n.dq
        parts.append(
            self._motion_entries(positions, all_vertices, mirrored.take(pair), row[pair], -1.0)
        )
        return parts, found.need - found.distance, row

    def _vertex_rows(
        self,
        positions: np.ndarray,
        all_vertices: np.ndarray,
        found: Contacts,
        other: Contacts,
        group_of: np.ndarray,
        row_offset: int,
        other_face: np.ndarray,
    ) -> tuple[list, np.ndarray, np.ndarray]:
        """Rows ``need - n.(v - q) - n.dv + n.dq`` for the vertices v of each contact's piece
        within ``window`` of the separating plane (n from the other object towards the
        piece, q the witness point on the other object, moving when it is a ribbon piece).

        Vertices on the plane are the contact itself, already in the witness row. Where two
        or more touch (the piece's edge or face) their rows are kept only if the other object
        touches with a face too, ``other_face`` (M,): a ribbon lying flat on a wall brings a
        vertex closer by tilting, while a face on a corner turns about it. ``other`` (M,) is
        ``found`` seen from the other object."""
        _, height, base, lever = self._side(positions, all_vertices, found)
        lowest = height.min(axis=1, initial=np.inf)[:, None]
        touching = height <= lowest + FACE_TOLERANCE
        several = (touching.sum(axis=1) >= 2) & ~other_face
        near = (height <= self.window) & ~(touching & several[:, None])
        m, v = np.nonzero(near)
        row = row_offset + np.arange(len(m))
        constant = found.need[m] - (found.distance[m] + height[m, v])
        own = -pose_gradient(found.normal[m], lever[m, v])
        parts = [sparse_entries(row, base[m, v], own)]
        pair = np.flatnonzero(found.other_ribbon[m] >= 0)
        if len(pair):
            parts.append(
                self._motion_entries(positions, all_vertices, other.take(m[pair]), row[pair], -1.0)
            )
        return parts, constant, group_of[m]

    def _corner_rows(
        self,
        iterate: Iterate,
        positions: np.ndarray,
        all_vertices: np.ndarray,
        found: Contacts,
        row_offset: int,
    ) -> tuple[list, np.ndarray, np.ndarray]:
        """Rows ``need - c_v - n_v.dv`` with each piece vertex's own distance ``c_v`` to the
        implant wall and its own normal ``n_v``: a wide ribbon lying in a curved implant
        touches the wall at several places whose normals differ."""
        distance, normal = self.world.corner_clearance(iterate, self.window)
        corner_first = np.concatenate([[0], np.cumsum([4 * len(q) for q in iterate.poses])[:-1]])
        index = corner_first[found.ribbon][:, None] + 4 * found.piece[:, None] + np.arange(8)
        near = distance[index] <= (found.distance + self.window)[:, None]
        m, v = np.nonzero(near)
        row = row_offset + np.arange(len(m))
        corner = index[m, v]
        pose = self._pose_first[found.ribbon[m]] + found.piece[m] + (v >= 4)
        vertex = all_vertices[self._piece_first[found.ribbon[m]] + found.piece[m], v]
        block = -pose_gradient(normal[corner], vertex - positions[pose])
        parts = [sparse_entries(row, self._pose_base[pose], block)]
        return parts, found.need[m] - distance[corner], m
