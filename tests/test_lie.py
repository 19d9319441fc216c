"""Property tests of ribbonplan.lie: SO(3) and SE(3) in closed form (mm, rad)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from ribbonplan import lie

SETTINGS = settings(max_examples=150, deadline=None)

#: Rotation angles (rad) that exercise every branch: zero, tiny, the series/closed-form
#: boundary, moderate, and close to pi.
SPECIAL_ANGLES = (
    0.0,
    1e-12,
    1e-9,
    1e-6,
    1e-3,
    lie.SMALL_ANGLE * (1 - 1e-9),
    lie.SMALL_ANGLE,
    lie.SMALL_ANGLE * (1 + 1e-9),
    0.5,
    math.pi / 2,
    2.0,
    3.0,
    math.pi - 1e-6,
    math.pi - 1e-9,
)

unit = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
directions = (
    st.tuples(unit, unit, unit)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: v / np.linalg.norm(v))
)
# Angles strictly below pi, where log(exp(phi)) == phi.
angles = st.one_of(st.sampled_from(SPECIAL_ANGLES), st.floats(0.0, math.pi - 1e-9))
rotation_vectors = st.builds(lambda a, d: a * d, angles, directions)
lengths = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
positions = st.tuples(lengths, lengths, lengths).map(np.array)
twists = st.builds(lambda rho, phi: np.concatenate([rho, phi]), positions, rotation_vectors)
poses = twists.map(lie.exp)


def _angle(xi: np.ndarray) -> float:
    return float(np.linalg.norm(xi[3:]))


def _ad(xi: np.ndarray) -> np.ndarray:
    """The 6x6 matrix of ad(xi) for (rho, phi) ordering."""
    A = np.zeros((6, 6))
    A[:3, :3] = A[3:, 3:] = lie.skew(xi[3:])
    A[:3, 3:] = lie.skew(xi[:3])
    return A


def _series_left_jacobian(A: np.ndarray) -> np.ndarray:
    """sum_n A^n / (n + 1)!, the top-right block of expm([[A, I], [0, 0]])."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = A
    M[:n, n:] = np.eye(n)
    return scipy.linalg.expm(M)[:n, n:]


def _assert_rotation(R: np.ndarray) -> None:
    np.testing.assert_allclose(
        np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


# --- skew, hat, vee ------------------------------------------------------------------------


@SETTINGS
@given(positions, positions)
def test_skew_is_cross_product_and_unskew_inverts_it(v, u):
    S = lie.skew(v)
    np.testing.assert_allclose(S @ u, np.cross(v, u), atol=1e-12)
    np.testing.assert_array_equal(S, -S.T)
    np.testing.assert_array_equal(lie.unskew(S), v)


@SETTINGS
@given(twists)
def test_vee_inverts_hat(xi):
    Xi = lie.hat(xi)
    assert Xi.shape == (4, 4)
    np.testing.assert_array_equal(Xi[3], 0.0)
    np.testing.assert_array_equal(Xi[:3, 3], xi[:3])
    np.testing.assert_array_equal(lie.vee(Xi), xi)


# --- exp and log -----------------------------------------------------------------------------


@SETTINGS
@given(rotation_vectors)
def test_so3_log_inverts_so3_exp(phi):
    R = lie.so3_exp(phi)
    _assert_rotation(R)
    np.testing.assert_allclose(lie.so3_log(R), phi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(R, scipy.linalg.expm(lie.skew(phi)), rtol=0, atol=1e-12)


@SETTINGS
@given(twists)
def test_se3_log_inverts_exp(xi):
    X = lie.exp(xi)
    np.testing.assert_allclose(lie.log(X), xi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lie.exp(lie.log(X)), X, rtol=0, atol=1e-12)


@SETTINGS
@given(twists)
def test_exp_agrees_with_matrix_exponential(xi):
    np.testing.assert_allclose(lie.exp(xi), scipy.linalg.expm(lie.hat(xi)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("gap", [1e-6, 1e-9])
def test_log_near_pi_round_trips(gap):
    rng = np.random.default_rng(7)
    axes = np.concatenate([np.eye(3), -np.eye(3), rng.normal(size=(200, 3))])
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    phi = (math.pi - gap) * axes
    R = lie.so3_exp(phi)
    np.testing.assert_allclose(lie.so3_log(R), phi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lie.so3_exp(lie.so3_log(R)), R, rtol=0, atol=1e-12)
    xi = np.concatenate([rng.uniform(-20, 20, size=phi.shape), phi], axis=-1)
    X = lie.exp(xi)
    np.testing.assert_allclose(lie.log(X), xi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(lie.exp(lie.log(X)), X, rtol=0, atol=1e-12)


@SETTINGS
@given(directions, positions)
def test_log_at_exactly_pi_is_a_valid_logarithm(axis, rho):
    R = lie.so3_exp(math.pi * axis)
    phi = lie.so3_log(R)
    np.testing.assert_allclose(np.linalg.norm(phi), math.pi, atol=1e-12)
    np.testing.assert_allclose(lie.so3_exp(phi), R, rtol=0, atol=1e-12)
    X = lie.exp(np.concatenate([rho, math.pi * axis]))
    np.testing.assert_allclose(lie.exp(lie.log(X)), X, rtol=0, atol=1e-12)


def test_zero_angle_gives_no_nan_or_warning():
    xi = np.zeros((2, 6))
    xi[1, :3] = (1.0, -2.0, 3.0)
    with np.errstate(all="raise"):
        values = [
            lie.so3_exp(xi[:, 3:]),
            lie.so3_log(np.eye(3)),
            lie.so3_left_jacobian(xi[:, 3:]),
            lie.so3_left_jacobian_inverse(xi[:, 3:]),
            lie.exp(xi),
            lie.log(lie.exp(xi)),
            lie.se3_left_jacobian(xi),
            lie.se3_left_jacobian_inverse(xi),
            lie.se3_right_jacobian(xi),
            lie.se3_right_jacobian_inverse(xi),
        ]
    for value in values:
        assert np.all(np.isfinite(value))
    np.testing.assert_array_equal(lie.exp(xi)[0], np.eye(4))
    np.testing.assert_array_equal(lie.exp(xi)[1, :3, 3], xi[1, :3])
    np.testing.assert_array_equal(lie.log(np.eye(4)), np.zeros(6))
    np.testing.assert_array_equal(lie.se3_left_jacobian(np.zeros(6)), np.eye(6))


# --- group axioms ---------------------------------------------------------------------------


@SETTINGS
@given(poses, poses, poses)
def test_group_axioms(X, Y, Z):
    identity = np.eye(4)
    # closure
    XY = X @ Y
    _assert_rotation(XY[:3, :3])
    np.testing.assert_array_equal(XY[3], [0.0, 0.0, 0.0, 1.0])
    # associativity
    np.testing.assert_allclose((X @ Y) @ Z, X @ (Y @ Z), rtol=0, atol=1e-10)
    # identity
    np.testing.assert_allclose(lie.exp(np.zeros(6)) @ X, X, rtol=0, atol=0)
    np.testing.assert_allclose(X @ lie.exp(np.zeros(6)), X, rtol=0, atol=0)
    # inverse
    np.testing.assert_allclose(X @ lie.inverse(X), identity, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lie.inverse(X) @ X, identity, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lie.inverse(XY), lie.inverse(Y) @ lie.inverse(X), atol=1e-10)


@SETTINGS
@given(twists)
def test_inverse_of_exp_is_exp_of_negative(xi):
    np.testing.assert_allclose(lie.inverse(lie.exp(xi)), lie.exp(-xi), rtol=0, atol=1e-12)
    np.testing.assert_allclose(lie.inverse(lie.exp(xi)), np.linalg.inv(lie.exp(xi)), atol=1e-10)


# --- adjoint --------------------------------------------------------------------------------


@SETTINGS
@given(poses, twists)
def test_adjoint_conjugates_exp(X, xi):
    left = X @ lie.exp(xi) @ lie.inverse(X)
    right = lie.exp(lie.adjoint(X) @ xi)
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        lie.adjoint(X) @ xi, lie.vee(X @ lie.hat(xi) @ lie.inverse(X)), rtol=0, atol=1e-9
    )


@SETTINGS
@given(poses, poses)
def test_adjoint_is_a_homomorphism(X, Y):
    np.testing.assert_allclose(lie.adjoint(X @ Y), lie.adjoint(X) @ lie.adjoint(Y), atol=1e-10)
    np.testing.assert_allclose(
        lie.adjoint(lie.inverse(X)), np.linalg.inv(lie.adjoint(X)), atol=1e-9
    )


# --- Jacobians ------------------------------------------------------------------------------

H = 1e-5


def _so3_fd_left(phi: np.ndarray) -> np.ndarray:
    """Central differences of so3_log(so3_exp(phi + h e_j) so3_exp(phi)^T) / h, columns j."""
    Rt = lie.so3_exp(phi).T
    plus = lie.so3_log(lie.so3_exp(phi + H * np.eye(3)) @ Rt)
    minus = lie.so3_log(lie.so3_exp(phi - H * np.eye(3)) @ Rt)
    return ((plus - minus) / (2 * H)).T


def _so3_fd_right(phi: np.ndarray) -> np.ndarray:
    Rt = lie.so3_exp(phi).T
    plus = lie.so3_log(Rt @ lie.so3_exp(phi + H * np.eye(3)))
    minus = lie.so3_log(Rt @ lie.so3_exp(phi - H * np.eye(3)))
    return ((plus - minus) / (2 * H)).T


def _se3_fd_left(xi: np.ndarray) -> np.ndarray:
    Xi = lie.inverse(lie.exp(xi))
    plus = lie.log(lie.exp(xi + H * np.eye(6)) @ Xi)
    minus = lie.log(lie.exp(xi - H * np.eye(6)) @ Xi)
    return ((plus - minus) / (2 * H)).T


def _se3_fd_right(xi: np.ndarray) -> np.ndarray:
    Xi = lie.inverse(lie.exp(xi))
    plus = lie.log(Xi @ lie.exp(xi + H * np.eye(6)))
    minus = lie.log(Xi @ lie.exp(xi - H * np.eye(6)))
    return ((plus - minus) / (2 * H)).T


@SETTINGS
@given(rotation_vectors)
def test_so3_jacobians_match_finite_differences(phi):
    np.testing.assert_allclose(lie.so3_left_jacobian(phi), _so3_fd_left(phi), atol=1e-7)
    np.testing.assert_allclose(lie.so3_right_jacobian(phi), _so3_fd_right(phi), atol=1e-7)
    series = _series_left_jacobian(lie.skew(phi))
    np.testing.assert_allclose(lie.so3_left_jacobian(phi), series, rtol=0, atol=1e-13)


@SETTINGS
@given(twists)
def test_se3_jacobians_match_finite_differences(xi):
    np.testing.assert_allclose(lie.se3_left_jacobian(xi), _se3_fd_left(xi), atol=1e-6)
    np.testing.assert_allclose(lie.se3_right_jacobian(xi), _se3_fd_right(xi), atol=1e-6)


@SETTINGS
@given(twists)
def test_se3_jacobians_match_series(xi):
    np.testing.assert_allclose(
        lie.se3_left_jacobian(xi), _series_left_jacobian(_ad(xi)), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        lie.se3_right_jacobian(xi), _series_left_jacobian(-_ad(xi)), rtol=0, atol=1e-12
    )


@SETTINGS
@given(twists)
def test_jacobians_times_inverses_are_identity(xi):
    phi = xi[3:]
    pairs = [
        (lie.so3_left_jacobian(phi), lie.so3_left_jacobian_inverse(phi)),
        (lie.so3_right_jacobian(phi), lie.so3_right_jacobian_inverse(phi)),
        (lie.se3_left_jacobian(xi), lie.se3_left_jacobian_inverse(xi)),
        (lie.se3_right_jacobian(xi), lie.se3_right_jacobian_inverse(xi)),
    ]
    for J, J_inverse in pairs:
        n = J.shape[-1]
        np.testing.assert_allclose(J @ J_inverse, np.eye(n), rtol=0, atol=1e-11)
        np.testing.assert_allclose(J_inverse @ J, np.eye(n), rtol=0, atol=1e-11)


@SETTINGS
@given(twists)
def test_jacobian_identities(xi):
    # J_l(xi) = Ad(exp(xi)) J_r(xi), and exp(xi) = exp(xi) so J_l(xi) xi = xi.
    Jl = lie.se3_left_jacobian(xi)
    Jr = lie.se3_right_jacobian(xi)
    np.testing.assert_allclose(Jl, lie.adjoint(lie.exp(xi)) @ Jr, rtol=0, atol=1e-10)
    np.testing.assert_allclose(Jl @ xi, xi, rtol=0, atol=1e-10)
    np.testing.assert_allclose(lie.se3_left_jacobian_inverse(xi) @ xi, xi, rtol=0, atol=1e-10)


@SETTINGS
@given(st.sampled_from(SPECIAL_ANGLES), directions)
def test_so3_left_jacobian_of_pure_rotation_is_exp_position_map(angle, axis):
    # exp((rho, phi)) has position J_l(phi) rho.
    phi = angle * axis
    rho = np.array([3.0, -1.0, 2.0])
    X = lie.exp(np.concatenate([rho, phi]))
    np.testing.assert_allclose(X[:3, 3], lie.so3_left_jacobian(phi) @ rho, rtol=0, atol=1e-14)


# --- batching -------------------------------------------------------------------------------


def _random_twists(shape: tuple[int, ...], seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(*shape, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    special = np.array(SPECIAL_ANGLES)
    angle = np.where(
        rng.random(shape) < 0.5, rng.choice(special, shape), rng.uniform(0, math.pi, shape)
    )
    return np.concatenate([rng.uniform(-10, 10, (*shape, 3)), angle[..., None] * axes], axis=-1)


BATCHED = [
    ("exp", lie.exp, lambda xi: xi),
    ("log", lie.log, lie.exp),
    ("hat", lie.hat, lambda xi: xi),
    ("vee", lie.vee, lie.hat),
    ("inverse", lie.inverse, lie.exp),
    ("adjoint", lie.adjoint, lie.exp),
    ("se3_left_jacobian", lie.se3_left_jacobian, lambda xi: xi),
    ("se3_left_jacobian_inverse", lie.se3_left_jacobian_inverse, lambda xi: xi),
    ("se3_right_jacobian", lie.se3_right_jacobian, lambda xi: xi),
    ("se3_right_jacobian_inverse", lie.se3_right_jacobian_inverse, lambda xi: xi),
    ("skew", lie.skew, lambda xi: xi[..., 3:]),
    ("unskew", lie.unskew, lambda xi: lie.skew(xi[..., 3:])),
    ("so3_exp", lie.so3_exp, lambda xi: xi[..., 3:]),
    ("so3_log", lie.so3_log, lambda xi: lie.so3_exp(xi[..., 3:])),
    ("so3_left_jacobian", lie.so3_left_jacobian, lambda xi: xi[..., 3:]),
    ("so3_left_jacobian_inverse", lie.so3_left_jacobian_inverse, lambda xi: xi[..., 3:]),
    ("so3_right_jacobian", lie.so3_right_jacobian, lambda xi: xi[..., 3:]),
    ("so3_right_jacobian_inverse", lie.so3_right_jacobian_inverse, lambda xi: xi[..., 3:]),
]


@pytest.mark.parametrize(("name", "function", "make_input"), BATCHED, ids=[b[0] for b in BATCHED])
def test_batched_equals_loop(name, function, make_input):
    inputs = make_input(_random_twists((5, 7)))
    batched = function(inputs)
    assert batched.shape[:2] == (5, 7), name
    looped = np.array([[function(inputs[i, j]) for j in range(7)] for i in range(5)])
    np.testing.assert_allclose(batched, looped, rtol=0, atol=1e-15)


def test_batched_broadcasts_scalar_shapes():
    xi = _random_twists((4,))
    assert lie.exp(xi[0]).shape == (4, 4)
    assert lie.exp(xi[None, None]).shape == (1, 1, 4, 4, 4)
    assert lie.log(lie.exp(xi)).shape == (4, 6)
    assert lie.se3_left_jacobian(xi).shape == (4, 6, 6)
    assert lie.so3_log(np.eye(3)).shape == (3,)
