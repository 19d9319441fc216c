"""The Lie groups SO(3) and SE(3) in closed form, batched over any leading axes.

Every function accepts arrays with arbitrary leading axes ``...`` and broadcasts them with
numpy; nothing loops over elements in Python. Lengths are millimetres and angles radians.

Conventions:
    * A pose is a 4x4 homogeneous matrix ``X = [[R, p], [0, 1]]`` with ``R`` in SO(3) and the
      position ``p`` in mm.
    * A twist ``xi`` is ordered ``(rho, phi)``: ``rho`` (3, mm) is the linear part and ``phi``
      (3, rad) the rotation vector. ``hat(xi) = [[skew(phi), rho], [0, 0]]``.
    * ``exp(xi) = [[so3_exp(phi), so3_left_jacobian(phi) @ rho], [0, 1]]``.
    * Left Jacobian: ``exp(xi + d) ~ exp(J_l(xi) d) @ exp(xi)``; right Jacobian:
      ``exp(xi + d) ~ exp(xi) @ exp(J_r(xi) d)``, with ``J_r(xi) = J_l(-xi)``
      (Barfoot, "State Estimation for Robotics", sections 7.1.5 and 7.1.6).

Below :data:`SMALL_ANGLE` every coefficient that is a ratio of vanishing quantities is taken
from its Taylor series (through the eighth power of the angle, which is exact to machine
precision there); above it the closed forms have no damaging cancellation. Denominators of
the closed forms are guarded so that neither branch of ``np.where`` produces NaN or a
division warning, even at an angle of exactly zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SMALL_ANGLE",
    "adjoint",
    "exp",
    "hat",
    "inverse",
    "log",
    "rodrigues_coefficients",
    "se3_left_jacobian",
    "se3_left_jacobian_inverse",
    "se3_right_jacobian",
    "se3_right_jacobian_inverse",
    "skew",
    "so3_exp",
    "so3_left_jacobian",
    "so3_left_jacobian_inverse",
    "so3_log",
    "so3_right_jacobian",
    "so3_right_jacobian_inverse",
    "unskew",
    "vee",
]

#: Rotation angles (rad) below this use Taylor series instead of closed forms.
SMALL_ANGLE = 0.1

Array = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# Scalar coefficients, functions of the squared angle t2 = theta**2 (shape (...)).
# --------------------------------------------------------------------------------------------


def _series(t2: Array, coefficients: Sequence[float] | Array) -> Array:
    """Horner evaluation of sum_i coefficients[i] * t2**i; with coefficients of shape (n, r, 1),
    r series at once, shape (r, *t2.shape)."""
    result = coefficients[-1] * np.ones_like(t2)
    for c in coefficients[-2::-1]:
        result = result * t2 + c
    return result


def _angle(t2: Array) -> tuple[Array, Array]:
    """(small, theta_safe): the small-angle mask and an angle that is 1 wherever it is small."""
    small = t2 < SMALL_ANGLE**2
    return small, np.sqrt(np.where(small, 1.0, t2))


_SIN_OVER = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880)


def _sin_over(t2: Array) -> Array:
    """sin(theta) / theta."""
    small, t = _angle(t2)
    series = _series(t2, _SIN_OVER)
    return np.where(small, series, np.sin(t) / t)


_ONE_MINUS_COS_OVER = (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)


def _one_minus_cos_over(t2: Array) -> Array:
    """(1 - cos(theta)) / theta**2, computed as 2 sin^2(theta/2) / theta**2."""
    small, t = _angle(t2)
    series = _series(t2, _ONE_MINUS_COS_OVER)
    return np.where(small, series, 2.0 * np.sin(0.5 * t) ** 2 / (t * t))


_MINUS_SIN_OVER = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)


def _minus_sin_over(t2: Array) -> Array:
    """(theta - sin(theta)) / theta**3."""
    small, t = _angle(t2)
    series = _series(t2, _MINUS_SIN_OVER)
    return np.where(small, series, (t - np.sin(t)) / t**3)


def _cos_quartic(t2: Array) -> Array:
    """(theta**2 + 2 cos(theta) - 2) / (2 theta**4)."""
    small, t = _angle(t2)
    series = _series(t2, (1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600))
    return np.where(small, series, (t * t - 4.0 * np.sin(0.5 * t) ** 2) / (2.0 * t**4))


def _sin_quintic(t2: Array) -> Array:
    """(2 theta - 3 sin(theta) + theta cos(theta)) / (2 theta**5)."""
    small, t = _angle(t2)
    series = _series(t2, (1 / 120, -1 / 2520, 1 / 120960, -1 / 9979200, 1 / 1245404160))
    closed = (2.0 * t - 3.0 * np.sin(t) + t * np.cos(t)) / (2.0 * t**5)
    return np.where(small, series, closed)


def _inverse_jacobian_coefficient(t2: Array) -> Array:
    """1/theta**2 - (1 + cos(theta)) / (2 theta sin(theta)) = 1/theta**2 - cot(theta/2)/(2 theta).

    Finite for 0 <= theta < 2 pi (the inverse Jacobian is singular at 2 pi).
    """
    small, t = _angle(t2)
    series = _series(t2, (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160))
    half = 0.5 * t
    sin_half = np.sin(half)
    sin_half = np.where(sin_half == 0.0, 1.0, sin_half)
    closed = 1.0 / (t * t) - np.cos(half) / (2.0 * t * sin_half)
    return np.where(small, series, closed)


_RODRIGUES_SERIES = np.array([_SIN_OVER, _ONE_MINUS_COS_OVER, _MINUS_SIN_OVER]).T[:, :, None]


def rodrigues_coefficients(angle_squared: ArrayLike) -> tuple[Array, Array, Array]:
    """The three coefficients of the SO(3) exponential and its left Jacobian.

    With ``K = skew(phi)`` and ``theta = |phi|``: ``so3_exp(phi) = I + a K + b K^2`` and
    ``so3_left_jacobian(phi) = I + b K + c K^2``. Useful for specialised closed forms.

    Args:
        angle_squared: squared rotation angles ``theta**2``, shape (...), rad^2.

    Returns:
        ``(a, b, c)``, each of shape (...): ``a = sin(theta)/theta``,
        ``b = (1 - cos(theta))/theta**2`` and ``c = (theta - sin(theta))/theta**3``, with
        theta in rad (Taylor series below :data:`SMALL_ANGLE`).
    """
    t2 = _as_array(angle_squared)
    shape, t2 = t2.shape, t2.reshape(-1)
    small = t2 < SMALL_ANGLE**2
    t = np.sqrt(np.where(small, 1.0, t2))
    sin_t = np.sin(t)
    a = sin_t / t
    b = 2.0 * np.sin(0.5 * t) ** 2 / (t * t)
    c = (t - sin_t) / (t * t * t)
    if small.any():  # the three series at once, only where needed (a hot path)
        a[small], b[small], c[small] = _series(t2[small], _RODRIGUES_SERIES)
    return a.reshape(shape), b.reshape(shape), c.reshape(shape)


def _as_array(a: ArrayLike) -> Array:
    return np.asarray(a, dtype=np.float64)


def _squared_norm(v: Array) -> Array:
    return np.einsum("...i,...i->...", v, v)


def _scale(c: Array, m: Array) -> Array:
    """Multiply matrices m (..., a, b) by scalars c (...)."""
    return c[..., None, None] * m


# --------------------------------------------------------------------------------------------
# SO(3)
# --------------------------------------------------------------------------------------------


def skew(v: ArrayLike) -> Array:
    """Skew-symmetric matrices with ``skew(v) @ u == cross(v, u)``.

    Args:
        v: vectors, shape (..., 3), any unit (mm or rad).

    Returns:
        Matrices, shape (..., 3, 3), in the unit of ``v``.
    """
    v = _as_array(v)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    rows = (
        np.stack([zero, -z, y], axis=-1),
        np.stack([z, zero, -x], axis=-1),
        np.stack([-y, x, zero], axis=-1),
    )
    return np.stack(rows, axis=-2)


def unskew(S: ArrayLike) -> Array:
    """Vectors of the skew-symmetric parts of matrices; inverse of :func:`skew`.

    Args:
        S: matrices, shape (..., 3, 3), any unit (mm or rad).

    Returns:
        Vectors ``v`` with ``skew(v) == (S - S^T) / 2``, shape (..., 3).
    """
    S = _as_array(S)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def so3_exp(phi: ArrayLike) -> Array:
    """Rotation matrices of rotation vectors (Rodrigues' formula).

    Args:
        phi: rotation vectors (axis times angle), shape (..., 3), rad.

    Returns:
        Rotation matrices, shape (..., 3, 3).
    """
    phi = _as_array(phi)
    t2 = _squared_norm(phi)
    K = skew(phi)
    return np.eye(3) + _scale(_sin_over(t2), K) + _scale(_one_minus_cos_over(t2), K @ K)


def so3_log(R: ArrayLike) -> Array:
    """Rotation vectors of rotation matrices, angle in [0, pi]; inverse of :func:`so3_exp`.

    The angle is ``atan2(sin, cos)`` of the antisymmetric part and the trace, which is accurate
    at every angle. For angles above pi/2 the axis is taken from the symmetric part,
    ``(R + R^T)/2 - cos(theta) I = (1 - cos(theta)) a a^T``, and signed by the antisymmetric
    part, so angles close to pi are recovered to machine precision. At exactly pi either sign of
    the axis is a valid answer.

    Args:
        R: rotation matrices, shape (..., 3, 3).

    Returns:
        Rotation vectors, shape (..., 3), rad, of norm at most pi.
    """
    R = _as_array(R)
    v = unskew(R)  # sin(theta) * axis
    sin = np.sqrt(_squared_norm(v))
    cos = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin, cos)

    # Small and moderate angles: phi = theta / sin(theta) * v.
    t2 = theta * theta
    series = _series(t2, (1.0, 1 / 6, 7 / 360, 31 / 15120, 127 / 604800))
    theta_over_sin = np.where(t2 < SMALL_ANGLE**2, series, theta / np.where(sin == 0, 1.0, sin))
    regular = theta_over_sin[..., None] * v

    large = theta[..., None] * _axis_from_symmetric_part(R, cos, v)
    return np.where((cos < 0.0)[..., None], large, regular)


def _axis_from_symmetric_part(R: Array, cos: Array, v: Array) -> Array:
    """Unit rotation axes of rotations (..., 3, 3) with angles above pi/2 (cos < 0).

    ``B = ((R + R^T)/2 - cos I) / (1 - cos) = a a^T``; its column with the largest diagonal entry
    is ``a_i a``, normalised and signed so that ``a . v >= 0`` (``v = sin(theta) a``). Elements
    with ``cos >= 0`` get a finite value that the caller discards.
    """
    one_minus_cos = np.maximum(1.0 - cos, 1.0)[..., None, None]  # >= 1 where used
    symmetric = 0.5 * (R + np.swapaxes(R, -1, -2))
    B = (symmetric - cos[..., None, None] * np.eye(3)) / one_minus_cos
    column = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
    axis = np.take_along_axis(B, column[..., None, None], axis=-1)[..., 0]
    axis = axis / np.sqrt(np.maximum(_squared_norm(axis), 1e-300))[..., None]
    sign = np.where(np.einsum("...i,...i->...", axis, v) < 0.0, -1.0, 1.0)
    return sign[..., None] * axis


def so3_left_jacobian(phi: ArrayLike) -> Array:
    """Left Jacobian of SO(3): ``so3_exp(phi + d) ~ so3_exp(J_l(phi) d) @ so3_exp(phi)``.

    Args:
        phi: rotation vectors, shape (..., 3), rad.

    Returns:
        Jacobians, shape (..., 3, 3), dimensionless.
    """
    phi = _as_array(phi)
    t2 = _squared_norm(phi)
    K = skew(phi)
    return np.eye(3) + _scale(_one_minus_cos_over(t2), K) + _scale(_minus_sin_over(t2), K @ K)


def so3_left_jacobian_inverse(phi: ArrayLike) -> Array:
    """Inverse of :func:`so3_left_jacobian`, in closed form; singular at angles 2 pi k, k > 0.

    Args:
        phi: rotation vectors, shape (..., 3), rad, of norm below 2 pi.

    Returns:
        Inverse Jacobians, shape (..., 3, 3), dimensionless.
    """
    phi = _as_array(phi)
    t2 = _squared_norm(phi)
    K = skew(phi)
    return np.eye(3) - 0.5 * K + _scale(_inverse_jacobian_coefficient(t2), K @ K)


def so3_right_jacobian(phi: ArrayLike) -> Array:
    """Right Jacobian of SO(3): ``so3_exp(phi + d) ~ so3_exp(phi) @ so3_exp(J_r(phi) d)``.

    Args:
        phi: rotation vectors, shape (..., 3), rad.

    Returns:
        Jacobians ``J_l(-phi)``, shape (..., 3, 3), dimensionless.
    """
    return so3_left_jacobian(-_as_array(phi))


def so3_right_jacobian_inverse(phi: ArrayLike) -> Array:
    """Inverse of :func:`so3_right_jacobian`; singular at angles 2 pi k, k > 0.

    Args:
        phi: rotation vectors, shape (..., 3), rad, of norm below 2 pi.

    Returns:
        Inverse Jacobians, shape (..., 3, 3), dimensionless.
    """
    return so3_left_jacobian_inverse(-_as_array(phi))


# --------------------------------------------------------------------------------------------
# SE(3)
# --------------------------------------------------------------------------------------------


def hat(xi: ArrayLike) -> Array:
    """The se(3) matrices of twists.

    Args:
        xi: twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad.

    Returns:
        Matrices ``[[skew(phi), rho], [0, 0]]``, shape (..., 4, 4).
    """
    xi = _as_array(xi)
    top = np.concatenate([skew(xi[..., 3:]), xi[..., :3, None]], axis=-1)
    bottom = np.zeros((*xi.shape[:-1], 1, 4))
    return np.concatenate([top, bottom], axis=-2)


def vee(Xi: ArrayLike) -> Array:
    """Twists of se(3) matrices; inverse of :func:`hat`.

    Args:
        Xi: matrices, shape (..., 4, 4); the rotation block's skew-symmetric part is used.

    Returns:
        Twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad.
    """
    Xi = _as_array(Xi)
    return np.concatenate([Xi[..., :3, 3], unskew(Xi[..., :3, :3])], axis=-1)


def _pose(R: Array, p: Array) -> Array:
    """Homogeneous matrices (..., 4, 4) of rotations (..., 3, 3) and positions (..., 3)."""
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    X = np.zeros((*shape, 4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def exp(xi: ArrayLike) -> Array:
    """Poses of twists, the exponential map of SE(3).

    Args:
        xi: twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad.

    Returns:
        Poses ``[[so3_exp(phi), so3_left_jacobian(phi) @ rho], [0, 1]]``, shape (..., 4, 4),
        positions in mm.
    """
    xi = _as_array(xi)
    rho, phi = xi[..., :3], xi[..., 3:]
    t2 = _squared_norm(phi)
    a, b, c = rodrigues_coefficients(t2)
    K = skew(phi)
    K2 = K @ K
    R = np.eye(3) + _scale(a, K) + _scale(b, K2)
    J = np.eye(3) + _scale(b, K) + _scale(c, K2)
    return _pose(R, np.einsum("...ij,...j->...i", J, rho))


def log(X: ArrayLike) -> Array:
    """Twists of poses, the logarithm of SE(3); rotation angle in [0, pi].

    Args:
        X: poses, shape (..., 4, 4), positions in mm.

    Returns:
        Twists ``(rho, phi)`` with ``exp(xi) == X``, shape (..., 6); rho in mm, phi in rad.
    """
    X = _as_array(X)
    phi = so3_log(X[..., :3, :3])
    rho = np.einsum("...ij,...j->...i", so3_left_jacobian_inverse(phi), X[..., :3, 3])
    return np.concatenate([rho, phi], axis=-1)


def inverse(X: ArrayLike) -> Array:
    """Inverses of poses in closed form, ``[[R^T, -R^T p], [0, 1]]``.

    Args:
        X: poses, shape (..., 4, 4), positions in mm.

    Returns:
        Inverse poses, shape (..., 4, 4), positions in mm.
    """
    X = _as_array(X)
    Rt = np.swapaxes(X[..., :3, :3], -1, -2)
    return _pose(Rt, -np.einsum("...ij,...j->...i", Rt, X[..., :3, 3]))


def _blocks(a: Array, b: Array, d: Array) -> Array:
    """6x6 matrices [[a, b], [0, d]] of 3x3 blocks (..., 3, 3)."""
    shape = np.broadcast_shapes(a.shape[:-2], b.shape[:-2], d.shape[:-2])
    M = np.zeros((*shape, 6, 6))
    M[..., :3, :3] = a
    M[..., :3, 3:] = b
    M[..., 3:, 3:] = d
    return M


def adjoint(X: ArrayLike) -> Array:
    """Adjoint matrices of poses: ``X @ exp(xi) @ inverse(X) == exp(adjoint(X) @ xi)``.

    Args:
        X: poses, shape (..., 4, 4), positions in mm.

    Returns:
        ``[[R, skew(p) @ R], [0, R]]``, shape (..., 6, 6), acting on twists ``(rho, phi)``
        (mm, rad).
    """
    X = _as_array(X)
    R = X[..., :3, :3]
    return _blocks(R, skew(X[..., :3, 3]) @ R, R)


def _q_matrix(rho: Array, phi: Array) -> Array:
    """Barfoot's Q(rho, phi), the upper-right block of the SE(3) left Jacobian (mm)."""
    t2 = _squared_norm(phi)
    P = skew(phi)
    Rh = skew(rho)
    PR = P @ Rh
    RP = Rh @ P
    PRP = PR @ P
    PPR = P @ PR
    RPP = RP @ P
    return (
        0.5 * Rh
        + _scale(_minus_sin_over(t2), PR + RP + PRP)
        + _scale(_cos_quartic(t2), PPR + RPP - 3.0 * PRP)
        + _scale(_sin_quintic(t2), PRP @ P + P @ PRP)
    )


def se3_left_jacobian(xi: ArrayLike) -> Array:
    """Left Jacobian of SE(3): ``exp(xi + d) ~ exp(J_l(xi) @ d) @ exp(xi)``.

    Args:
        xi: twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad.

    Returns:
        ``[[J, Q], [0, J]]`` with ``J = so3_left_jacobian(phi)``, shape (..., 6, 6), acting on
        twist increments (mm, rad).
    """
    xi = _as_array(xi)
    J = so3_left_jacobian(xi[..., 3:])
    return _blocks(J, _q_matrix(xi[..., :3], xi[..., 3:]), J)


def se3_left_jacobian_inverse(xi: ArrayLike) -> Array:
    """Inverse of :func:`se3_left_jacobian` in closed form; singular at angles 2 pi k, k > 0.

    Args:
        xi: twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad, angle below 2 pi.

    Returns:
        ``[[J^-1, -J^-1 Q J^-1], [0, J^-1]]``, shape (..., 6, 6), acting on twist increments
        (mm, rad).
    """
    xi = _as_array(xi)
    Ji = so3_left_jacobian_inverse(xi[..., 3:])
    return _blocks(Ji, -Ji @ _q_matrix(xi[..., :3], xi[..., 3:]) @ Ji, Ji)


def se3_right_jacobian(xi: ArrayLike) -> Array:
    """Right Jacobian of SE(3): ``exp(xi + d) ~ exp(xi) @ exp(J_r(xi) @ d)``.

    Args:
        xi: twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad.

    Returns:
        ``se3_left_jacobian(-xi)``, shape (..., 6, 6), acting on twist increments (mm, rad).
    """
    return se3_left_jacobian(-_as_array(xi))


def se3_right_jacobian_inverse(xi: ArrayLike) -> Array:
    """Inverse of :func:`se3_right_jacobian`; singular at angles 2 pi k, k > 0.

    Args:
        xi: twists ``(rho, phi)``, shape (..., 6); rho in mm, phi in rad, angle below 2 pi.

    Returns:
        ``se3_left_jacobian_inverse(-xi)``, shape (..., 6, 6), acting on twist increments
        (mm, rad).
    """
    return se3_left_jacobian_inverse(-_as_array(xi))
