"""Ribbon solids: cross-section corners, the dwell box, dense sweeps and tube meshes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from ribbonplan.geometry.ribbon import (
    TUBE_FACES_PER_GAP,
    RibbonSpec,
    cross_section_corners,
    dense_sweep,
    dwell_vertices,
    piece_vertices,
    tube_mesh,
)
from ribbonplan.kinematics import integrate

WIDTH, THICKNESS = 7.5, 2.5


def spec(dwell_length: float = 10.0) -> RibbonSpec:
    return RibbonSpec("r", 3, WIDTH, THICKNESS, np.eye(4), dwell_length)


def test_corners_of_identity_pose():
    corners = cross_section_corners(np.eye(4), WIDTH, THICKNESS)
    # t = x, n = y, b = z: the order is (+b,+n), (-b,+n), (-b,-n), (+b,-n).
    expected = [[0, 1.25, 3.75], [0, 1.25, -3.75], [0, -1.25, -3.75], [0, -1.25, 3.75]]
    np.testing.assert_allclose(corners, expected)


def test_piece_and_dwell_volumes():
    poses = integrate(np.eye(4), np.array([[2.0, 0.0, 0.0]]))
    hull = trimesh.convex.convex_hull(piece_vertices(poses, WIDTH, THICKNESS)[0])
    assert hull.volume == pytest.approx(2.0 * WIDTH * THICKNESS)
    dwell = trimesh.convex.convex_hull(dwell_vertices(spec(10.0)))
    assert dwell.volume == pytest.approx(10.0 * WIDTH * THICKNESS)
    assert dwell.bounds[0][0] == pytest.approx(-10.0) and dwell.bounds[1][0] == pytest.approx(0.0)


def test_piece_vertices_of_many_chains_at_once_equal_each_chain_alone():
    chains = np.stack(
        [
            integrate(np.eye(4), np.array([[2.0, k, w], [1.5, -w, k]]))
            for k, w in [(0.1, 0.0), (0.0, 0.05), (-0.08, 0.03)]
        ],
        axis=1,
    )  # (3 poses, 3 chains, 4, 4)
    batched = piece_vertices(chains, WIDTH, THICKNESS)
    assert batched.shape == (2, 3, 8, 3)
    for c in range(3):
        np.testing.assert_array_equal(batched[:, c], piece_vertices(chains[:, c], WIDTH, THICKNESS))


def test_dense_sweep_spacing_and_step_indices():
    steps = np.array([[2.0, 0.1, 0.02], [0.35, 0.0, 0.0], [1.0, -0.05, 0.0]])
    poses = integrate(np.eye(4), steps)
    sweep = dense_sweep(spec(), poses, steps, spacing=0.1)
    # dwell end, start, then ceil(s / 0.1) samples per step
    assert len(sweep.poses) == 2 + 20 + 4 + 10
    np.testing.assert_array_equal(sweep.step, [-1] + [0] * 20 + [1] * 4 + [2] * 10)
    gaps = np.linalg.norm(np.diff(sweep.poses[1:, :3, 3], axis=0), axis=1)
    assert gaps.max() <= 0.1 + 1e-12
    np.testing.assert_allclose(sweep.poses[-1], poses[-1], atol=1e-12)
    np.testing.assert_allclose(sweep.poses[0][:3, 3], [-10.0, 0, 0])


def test_straight_tube_is_a_watertight_box():
    steps = np.tile([2.0, 0.0, 0.0], (5, 1))
    sweep = dense_sweep(spec(10.0), integrate(np.eye(4), steps), steps, spacing=0.5)
    tube = tube_mesh(sweep.poses, WIDTH, THICKNESS)
    assert tube.is_watertight and tube.is_winding_consistent
    assert tube.volume == pytest.approx(20.0 * WIDTH * THICKNESS)
    assert len(tube.faces) == TUBE_FACES_PER_GAP * (len(sweep.poses) - 1) + 4


def test_bent_tube_volume_follows_pappus():
    # Bending about the binormal: the section's centroid travels the arc; volume = area x arc.
    kappa, length = 0.1, 10.0
    steps = np.tile([1.0, kappa * 1.0, 0.0], (int(length), 1))
    sweep = dense_sweep(spec(0.0), integrate(np.eye(4), steps), steps, spacing=0.05)
    tube = tube_mesh(sweep.poses, WIDTH, THICKNESS)
    assert tube.is_watertight
    assert tube.volume == pytest.approx(length * WIDTH * THICKNESS, rel=1e-4)


def test_twisted_tube_stays_closed():
    steps = np.tile([1.0, 0.0, 0.05], (20, 1))
    sweep = dense_sweep(spec(5.0), integrate(np.eye(4), steps), steps, spacing=0.1)
    tube = tube_mesh(sweep.poses, WIDTH, THICKNESS)
    assert tube.is_watertight and tube.volume > 0
    # A twisted straight ribbon keeps its volume: area x length.
    assert tube.volume == pytest.approx(25.0 * WIDTH * THICKNESS, rel=1e-5)
    assert math.isclose(
        np.linalg.norm(tube.vertices[4 * len(sweep.poses) - 1] - [20.0, 0, 0]),
        math.hypot(WIDTH / 2, THICKNESS / 2),
        rel_tol=1e-9,
    )
