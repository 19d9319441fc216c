"""Property tests of ribbonplan.kinematics: Frenet-Serret ribbons of steps (mm, rad)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ribbonplan import kinematics, lie

SETTINGS = settings(max_examples=100, deadline=None)


def _floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


unit = _floats(-1.0, 1.0)
vectors = st.tuples(unit, unit, unit).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.1)
start_poses = st.builds(
    lambda rho, axis, angle: lie.exp(np.concatenate([rho, angle * axis / np.linalg.norm(axis)])),
    st.tuples(_floats(-100, 100), _floats(-100, 100), _floats(-100, 100)).map(np.array),
    vectors,
    _floats(0.0, math.pi),
)
step_lengths = _floats(1e-3, 5.0)
# Steps (s, k, w) with turn and twist angles up to 1 rad per step, including exact zeros.
turns = st.one_of(st.just(0.0), _floats(-1.0, 1.0))
steps_strategy = st.tuples(step_lengths, turns, turns).map(np.array)
controls_strategy = st.tuples(_floats(0.01, 20.0), _floats(-2.0, 2.0), _floats(-2.0, 2.0))
deltas = _floats(1e-3, 2.0)


def _plan_u(v: float, kappa: float, tau: float) -> np.ndarray:
    """The plan format's U of controls (v, kappa, tau)."""
    return np.array(
        [
            [0.0, -v * kappa, 0.0, v],
            [v * kappa, 0.0, -v * tau, 0.0],
            [0.0, v * tau, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )


def _random_steps(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.1, 3.0, shape)
    return np.stack([s, s * rng.uniform(-0.5, 0.5, shape), s * rng.uniform(-0.5, 0.5, shape)], -1)


def _random_poses(shape: tuple[int, ...], seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return lie.exp(
        np.concatenate(
            [rng.uniform(-50, 50, (*shape, 3)), rng.uniform(-2, 2, (*shape, 3))], axis=-1
        )
    )


def _assert_poses(X: np.ndarray) -> None:
    R = X[..., :3, :3]
    np.testing.assert_allclose(
        np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(X[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], X.shape[:-1]))


# --- frames, twists, transforms -------------------------------------------------------------


@SETTINGS
@given(vectors, vectors, vectors)
def test_pose_from_frame_is_orthonormal_right_handed(position, tangent, other):
    assume(np.linalg.norm(np.cross(tangent, other)) > 0.05)
    binormal = 3.0 * np.cross(tangent, other) + 1e-3 * tangent  # roughly perpendicular
    X = kinematics.pose_from_frame(position, tangent, binormal)
    _assert_poses(X)
    t, n, b, p = X[:3, 0], X[:3, 1], X[:3, 2], X[:3, 3]
    np.testing.assert_allclose(t, tangent / np.linalg.norm(tangent), atol=1e-14)
    np.testing.assert_allclose(n, np.cross(b, t), atol=1e-14)
    np.testing.assert_allclose(p, position, atol=0)
    assert np.dot(b, binormal) > 0


def test_pose_from_frame_batched():
    rng = np.random.default_rng(5)
    t = rng.normal(size=(4, 3, 3))
    b = np.cross(t, rng.normal(size=(4, 3, 3)))
    p = rng.normal(size=(4, 3, 3))
    X = kinematics.pose_from_frame(p, t, b)
    assert X.shape == (4, 3, 4, 4)
    looped = np.array(
        [
            [kinematics.pose_from_frame(p[i, j], t[i, j], b[i, j]) for j in range(3)]
            for i in range(4)
        ]
    )
    np.testing.assert_array_equal(X, looped)
    np.testing.assert_allclose(
        kinematics.pose_from_frame([1, 2, 3], [2, 0, 0], [0, 0, 5]),
        [[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]],
    )


@SETTINGS
@given(controls_strategy, deltas)
def test_step_twist_hat_is_delta_u_of_plan_format(controls, delta):
    v, kappa, tau = controls
    steps = kinematics.steps_from_controls(np.array(controls), delta)
    xi = kinematics.step_twist(steps)
    np.testing.assert_allclose(lie.hat(xi), delta * _plan_u(v, kappa, tau), rtol=1e-14, atol=1e-15)
    X = kinematics.step_transform(steps)
    np.testing.assert_allclose(
        X, scipy.linalg.expm(delta * _plan_u(v, kappa, tau)), rtol=0, atol=1e-11
    )


def test_step_twist_layout():
    np.testing.assert_array_equal(
        kinematics.step_twist([2.0, 0.3, -0.4]), [2.0, 0.0, 0.0, -0.4, 0.0, 0.3]
    )


@SETTINGS
@given(steps_strategy)
def test_step_transform_agrees_with_lie_exp(steps):
    X = kinematics.step_transform(steps)
    np.testing.assert_allclose(X, lie.exp(kinematics.step_twist(steps)), rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        X, scipy.linalg.expm(lie.hat(kinematics.step_twist(steps))), rtol=0, atol=1e-12
    )
    _assert_poses(X)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-4, lie.SMALL_ANGLE, 1.0, 3.0, math.pi])
def test_step_transform_at_special_angles(angle):
    rng = np.random.default_rng(2)
    direction = rng.normal(size=(50, 2))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    steps = np.concatenate([rng.uniform(0.01, 5.0, (50, 1)), angle * direction], axis=-1)
    with np.errstate(all="raise"):
        X = kinematics.step_transform(steps)
    np.testing.assert_allclose(X, lie.exp(kinematics.step_twist(steps)), rtol=0, atol=1e-14)


# --- controls and steps ---------------------------------------------------------------------


@SETTINGS
@given(controls_strategy, deltas)
def test_controls_steps_round_trip(controls, delta):
    controls = np.array(controls)
    steps = kinematics.steps_from_controls(controls, delta)
    s, k, w = steps
    np.testing.assert_allclose(s, delta * controls[0], rtol=1e-15)
    np.testing.assert_allclose(k, s * controls[1], rtol=1e-15)
    np.testing.assert_allclose(w, s * controls[2], rtol=1e-15)
    np.testing.assert_allclose(
        kinematics.controls_from_steps(steps, delta), controls, rtol=1e-13, atol=1e-15
    )


@SETTINGS
@given(steps_strategy, deltas)
def test_steps_controls_round_trip(steps, delta):
    controls = kinematics.controls_from_steps(steps, delta)
    np.testing.assert_allclose(
        kinematics.steps_from_controls(controls, delta), steps, rtol=1e-13, atol=1e-15
    )


def test_controls_steps_batched():
    steps = _random_steps((3, 4))
    controls = kinematics.controls_from_steps(steps, 0.5)
    assert controls.shape == (3, 4, 3)
    np.testing.assert_allclose(kinematics.steps_from_controls(controls, 0.5), steps, rtol=1e-14)


@pytest.mark.parametrize("s", [0.0, -1.0, math.nan])
def test_controls_from_steps_rejects_non_positive_step_length(s):
    steps = np.array([[1.0, 0.1, 0.1], [s, 0.1, 0.2]])
    with pytest.raises(ValueError, match=r"step length s must be > 0.*index \(1,\)"):
        kinematics.controls_from_steps(steps, 1.0)


@pytest.mark.parametrize("delta", [0.0, -1.0, math.inf, math.nan])
def test_bad_delta_is_rejected(delta):
    with pytest.raises(ValueError, match="delta"):
        kinematics.steps_from_controls([1.0, 0.0, 0.0], delta)
    with pytest.raises(ValueError, match="delta"):
        kinematics.controls_from_steps([1.0, 0.0, 0.0], delta)


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="steps"):
        kinematics.step_transform(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="start"):
        kinematics.integrate(np.eye(3), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="steps"):
        kinematics.integrate(np.eye(4), np.zeros(3))
    with pytest.raises(ValueError, match="fractions"):
        kinematics.arc_points(np.eye(4), np.zeros(3), np.zeros((2, 2)))


# --- integration ----------------------------------------------------------------------------


@SETTINGS
@given(
    start_poses, st.lists(step_lengths, min_size=1, max_size=30), _floats(0.01, 2.0), st.booleans()
)
def test_constant_curvature_traces_a_circle(start, lengths, kappa, negative):
    kappa = -kappa if negative else kappa
    s = np.array(lengths)
    steps = np.stack([s, kappa * s, np.zeros_like(s)], axis=-1)
    X = kinematics.integrate(start, steps)
    assert X.shape == (len(s) + 1, 4, 4)
    _assert_poses(X)
    t0, n0, b0, p0 = start[:3, 0], start[:3, 1], start[:3, 2], start[:3, 3]
    sigma = np.concatenate([[0.0], np.cumsum(s)])
    angle = kappa * sigma
    expected = p0 + np.sin(angle)[:, None] / kappa * t0 + (1 - np.cos(angle))[:, None] / kappa * n0
    np.testing.assert_allclose(X[:, :3, 3], expected, rtol=0, atol=1e-9)
    centre = p0 + n0 / kappa
    np.testing.assert_allclose(
        np.linalg.norm(X[:, :3, 3] - centre, axis=-1), 1 / abs(kappa), rtol=1e-12
    )
    np.testing.assert_allclose(X[:, :3, 2], np.broadcast_to(b0, (len(s) + 1, 3)), atol=1e-12)
    np.testing.assert_allclose(
        X[:, :3, 0], np.cos(angle)[:, None] * t0 + np.sin(angle)[:, None] * n0, atol=1e-12
    )


@SETTINGS
@given(
    start_poses,
    st.lists(step_lengths, min_size=1, max_size=30),
    _floats(0.05, 2.0),
    _floats(-2.0, 2.0),
)
def test_constant_curvature_and_torsion_traces_a_helix(start, lengths, kappa, tau):
    s = np.array(lengths)
    steps = np.stack([s, kappa * s, tau * s], axis=-1)
    X = kinematics.integrate(start, steps)
    t0, n0, b0, p0 = start[:3, 0], start[:3, 1], start[:3, 2], start[:3, 3]
    norm2 = kappa**2 + tau**2
    axis = (tau * t0 + kappa * b0) / math.sqrt(norm2)  # the Darboux vector's direction
    on_axis = p0 + kappa / norm2 * n0
    offset = X[:, :3, 3] - on_axis
    radial = offset - (offset @ axis)[:, None] * axis
    np.testing.assert_allclose(np.linalg.norm(radial, axis=-1), kappa / norm2, rtol=1e-9)
    sigma = np.concatenate([[0.0], np.cumsum(s)])
    np.testing.assert_allclose(
        (X[:, :3, 3] - p0) @ axis, sigma * tau / math.sqrt(norm2), rtol=0, atol=1e-9
    )


@SETTINGS
@given(start_poses, st.lists(st.tuples(step_lengths, turns), min_size=1, max_size=30))
def test_zero_curvature_is_a_straight_line_twisted_by_total_torsion(start, pairs):
    s = np.array([p[0] for p in pairs])
    w = np.array([p[1] for p in pairs])
    steps = np.stack([s, np.zeros_like(s), w], axis=-1)
    X = kinematics.integrate(start, steps)
    t0, n0, b0, p0 = start[:3, 0], start[:3, 1], start[:3, 2], start[:3, 3]
    sigma = np.concatenate([[0.0], np.cumsum(s)])
    np.testing.assert_allclose(X[:, :3, 3], p0 + sigma[:, None] * t0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(X[-1, :3, 3] - p0), s.sum(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(X[:, :3, 0], np.broadcast_to(t0, X[:, :3, 0].shape), atol=1e-14)
    # The binormal turns about the tangent (right-handed) by the running sum of w.
    total = np.concatenate([[0.0], np.cumsum(w)])[:, None]
    np.testing.assert_allclose(
        X[:, :3, 2], np.cos(total) * b0 + np.sin(total) * np.cross(t0, b0), atol=1e-12
    )
    np.testing.assert_allclose(
        X[:, :3, 1], np.cos(total) * n0 + np.sin(total) * np.cross(t0, n0), atol=1e-12
    )


def test_integrate_of_no_steps_is_the_start():
    start = _random_poses(())
    X = kinematics.integrate(start, np.zeros((0, 3)))
    assert X.shape == (1, 4, 4)
    np.testing.assert_array_equal(X[0], start)
    starts = _random_poses((2, 3))
    X = kinematics.integrate(starts, np.zeros((2, 3, 0, 3)))
    assert X.shape == (2, 3, 1, 4, 4)
    np.testing.assert_array_equal(X[..., 0, :, :], starts)


def test_integrate_batched_equals_per_sequence():
    steps = _random_steps((2, 5, 12))
    starts = _random_poses((2, 5))
    X = kinematics.integrate(starts, steps)
    assert X.shape == (2, 5, 13, 4, 4)
    for i in range(2):
        for j in range(5):
            np.testing.assert_allclose(
                X[i, j], kinematics.integrate(starts[i, j], steps[i, j]), rtol=0, atol=1e-15
            )
    # One start shared by K candidate sequences.
    shared = kinematics.integrate(starts[0, 0], steps[0])
    assert shared.shape == (5, 13, 4, 4)
    for j in range(5):
        np.testing.assert_allclose(
            shared[j], kinematics.integrate(starts[0, 0], steps[0, j]), rtol=0, atol=1e-15
        )


def test_integrate_is_the_running_product_of_step_transforms():
    steps = _random_steps((40,))
    start = _random_poses(())
    X = kinematics.integrate(start, steps)
    expected = start.copy()
    for i, step in enumerate(steps):
        expected = expected @ scipy.linalg.expm(lie.hat(kinematics.step_twist(step)))
        np.testing.assert_allclose(X[i + 1], expected, rtol=0, atol=1e-10)
    _assert_poses(X)


# --- propagate and arc points ---------------------------------------------------------------


@SETTINGS
@given(start_poses, steps_strategy)
def test_propagate_equals_integrate_of_one_step(start, steps):
    np.testing.assert_allclose(
        kinematics.propagate(start, steps),
        kinematics.integrate(start, steps[None])[1],
        rtol=0,
        atol=1e-15,
    )


def test_propagate_batched():
    poses = _random_poses((6,))
    steps = _random_steps((6,))
    X = kinematics.propagate(poses, steps)
    assert X.shape == (6, 4, 4)
    for i in range(6):
        np.testing.assert_allclose(
            X[i], kinematics.integrate(poses[i], steps[i][None])[1], rtol=0, atol=1e-15
        )
    # K sampled controls from one pose (RRT extension).
    fan = kinematics.propagate(poses[0], steps)
    assert fan.shape == (6, 4, 4)
    np.testing.assert_allclose(fan, poses[0] @ kinematics.step_transform(steps), atol=0)


@SETTINGS
@given(start_poses, steps_strategy, st.lists(_floats(0.0, 1.0), min_size=1, max_size=8))
def test_arc_points_interpolate_the_step(start, steps, fractions):
    fractions = np.array([0.0, *fractions, 1.0])
    X = kinematics.arc_points(start, steps, fractions)
    assert X.shape == (len(fractions), 4, 4)
    np.testing.assert_allclose(X[0], start, rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[-1], kinematics.propagate(start, steps), rtol=0, atol=1e-12)
    # A fraction f of a step is the step (f s, f k, f w).
    np.testing.assert_allclose(
        X, kinematics.propagate(start, fractions[:, None] * steps), rtol=0, atol=1e-12
    )
    _assert_poses(X)


def test_arc_points_of_a_bend_lie_on_its_circle():
    start = _random_poses(())
    kappa = 0.4
    steps = np.array([2.0, 2.0 * kappa, 0.0])
    X = kinematics.arc_points(start, steps, np.linspace(0.0, 1.0, 11))
    centre = start[:3, 3] + start[:3, 1] / kappa
    np.testing.assert_allclose(np.linalg.norm(X[:, :3, 3] - centre, axis=-1), 1 / kappa, rtol=1e-12)


def test_arc_points_batched():
    poses = _random_poses((3, 4))
    steps = _random_steps((3, 4))
    fractions = np.linspace(0.0, 1.0, 5)
    X = kinematics.arc_points(poses, steps, fractions)
    assert X.shape == (3, 4, 5, 4, 4)
    for i in range(3):
        for j in range(4):
            np.testing.assert_allclose(
                X[i, j], kinematics.arc_points(poses[i, j], steps[i, j], fractions), atol=1e-15
            )
    np.testing.assert_allclose(X[..., -1, :, :], kinematics.propagate(poses, steps), atol=1e-12)
    fan = kinematics.arc_points(poses[0, 0], steps, fractions)  # one pose, many steps
    assert fan.shape == (3, 4, 5, 4, 4)
