"""Ribbon kinematics: poses of a Frenet-Serret frame swept along per-step controls.

A pose is a 4x4 homogeneous matrix ``X = [t n b p; 0 0 0 1]`` (columns tangent, normal,
binormal, position in mm; ``n = b x t``). Step ``i`` of a ribbon is ``(s, k, w)``: the step
length ``s`` (mm), the turn angle ``k = s * kappa`` (rad) about the binormal and the twist angle
``w = s * tau`` (rad) about the tangent. Its body twist is ``xi = (s, 0, 0 | w, 0, k)`` and
``X[i + 1] = X[i] @ exp(hat(xi))``. With controls ``(v, kappa, tau)`` (mm per unit time, rad/mm,
rad/mm) held for a duration ``delta``, ``hat(xi) == delta * U`` with the plan format's
``U = [[0, -v kappa, 0, v], [v kappa, 0, -v tau, 0], [0, v tau, 0, 0], [0, 0, 0, 0]]``.

All functions broadcast over leading axes ``...``. Lengths are millimetres, angles radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ribbonplan import lie

__all__ = [
    "arc_points",
    "controls_from_steps",
    "integrate",
    "pose_from_frame",
    "propagate",
    "step_transform",
    "step_twist",
    "steps_from_controls",
]

Array = NDArray[np.float64]


def _last_axis(name: str, a: ArrayLike, size: int) -> Array:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != size:
        raise ValueError(f"{name} must have shape (..., {size}), got {a.shape}")
    return a


def _poses(name: str, a: ArrayLike) -> Array:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim < 2 or a.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {a.shape}")
    return a


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def pose_from_frame(position: ArrayLike, tangent: ArrayLike, binormal: ArrayLike) -> Array:
    """Poses of a position, tangent and binormal.

    The tangent is normalised, ``n = b x t`` is normalised, and the binormal is replaced by
    ``t x n`` so that the frame is orthonormal and right-handed. The caller checks that the
    tangent and binormal are (close to) perpendicular; this function only builds the matrix.

    Args:
        position: positions, shape (..., 3), mm.
        tangent: tangent directions, shape (..., 3), any length (not zero).
        binormal: binormal directions, shape (..., 3), any length, not parallel to the tangent.

    Returns:
        Poses ``[t n b p; 0 0 0 1]``, shape (..., 4, 4), positions in mm.
    """
    p = _last_axis("position", position, 3)
    t = _unit(_last_axis("tangent", tangent, 3))
    b = _last_axis("binormal", binormal, 3)
    n = _unit(np.cross(b, t))
    b = np.cross(t, n)
    shape = np.broadcast_shapes(p.shape, t.shape, b.shape)[:-1]
    X = np.zeros((*shape, 4, 4))
    X[..., :3, 0] = t
    X[..., :3, 1] = n
    X[..., :3, 2] = b
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def step_twist(steps: ArrayLike) -> Array:
    """Body twists of steps.

    Args:
        steps: ``(s, k, w)``, shape (..., 3): step length (mm), turn angle (rad), twist angle
            (rad).

    Returns:
        Twists ``(s, 0, 0, w, 0, k)`` ordered ``(rho, phi)``, shape (..., 6), mm and rad.
    """
    steps = _last_axis("steps", steps, 3)
    s, k, w = steps[..., 0], steps[..., 1], steps[..., 2]
    zero = np.zeros_like(s)
    return np.stack([s, zero, zero, w, zero, k], axis=-1)


def step_transform(steps: ArrayLike) -> Array:
    """Relative poses of steps, ``lie.exp(step_twist(steps))`` in a specialised closed form.

    With ``phi = (w, 0, k)``, ``theta = |phi|`` and the coefficients ``a, b, c`` of
    :func:`ribbonplan.lie.rodrigues_coefficients`, the rotation is ``I + a K + b K^2`` and the
    position ``s (1 - c k^2, b k, c w k)`` (the first column of the left Jacobian times ``s``).

    Args:
        steps: ``(s, k, w)``, shape (..., 3): step length (mm), turn angle (rad), twist angle
            (rad).

    Returns:
        Poses of the end of each step in the frame of its start, shape (..., 4, 4), mm.
    """
    steps = _last_axis("steps", steps, 3)
    s, k, w = steps[..., 0], steps[..., 1], steps[..., 2]
    kk, ww, wk = k * k, w * w, w * k
    a, b, c = lie.rodrigues_coefficients(kk + ww)
    X = np.zeros((*steps.shape[:-1], 4, 4))
    X[..., 0, 0] = 1.0 - b * kk
    X[..., 0, 1] = -a * k
    X[..., 0, 2] = b * wk
    X[..., 1, 0] = a * k
    X[..., 1, 1] = 1.0 - b * (kk + ww)
    X[..., 1, 2] = -a * w
    X[..., 2, 0] = b * wk
    X[..., 2, 1] = a * w
    X[..., 2, 2] = 1.0 - b * ww
    X[..., 0, 3] = s * (1.0 - c * kk)
    X[..., 1, 3] = s * b * k
    X[..., 2, 3] = s * c * wk
    X[..., 3, 3] = 1.0
    return X


def _check_delta(delta: float) -> float:
    delta = float(delta)
    if not (np.isfinite(delta) and delta > 0.0):
        raise ValueError(f"delta must be a finite duration > 0, got {delta}")
    return delta


def steps_from_controls(controls: ArrayLike, delta: float) -> Array:
    """Steps of controls held for a duration.

    Args:
        controls: ``(v, kappa, tau)``, shape (..., 3): speed (mm per unit time), curvature
            (rad/mm) and torsion (rad/mm).
        delta: the duration every control is held (time units of ``v``), > 0.

    Returns:
        ``(s, k, w) = (delta v, s kappa, s tau)``, shape (..., 3): mm, rad, rad.

    Raises:
        ValueError: ``controls`` is not (..., 3) or ``delta`` is not a finite positive number.
    """
    controls = _last_axis("controls", controls, 3)
    delta = _check_delta(delta)
    s = delta * controls[..., 0]
    return np.stack([s, s * controls[..., 1], s * controls[..., 2]], axis=-1)


def controls_from_steps(steps: ArrayLike, delta: float) -> Array:
    """Controls of steps, the inverse of :func:`steps_from_controls`.

    Args:
        steps: ``(s, k, w)``, shape (..., 3): step length (mm, > 0), turn angle (rad), twist
            angle (rad).
        delta: the duration every control is held (time units of ``v``), > 0.

    Returns:
        ``(v, kappa, tau) = (s / delta, k / s, w / s)``, shape (..., 3): mm per unit time,
        rad/mm, rad/mm.

    Raises:
        ValueError: a step length is not > 0 (curvature and torsion are undefined), ``steps``
            is not (..., 3), or ``delta`` is not a finite positive number.
    """
    steps = _last_axis("steps", steps, 3)
    delta = _check_delta(delta)
    s = steps[..., 0]
    bad = ~(s > 0.0)
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"step length s must be > 0 to define curvature and torsion, "
            f"got s = {s[index]} at index {index}"
        )
    return np.stack([s / delta, steps[..., 1] / s, steps[..., 2] / s], axis=-1)


def integrate(start: ArrayLike, steps: ArrayLike) -> Array:
    """Poses of whole step sequences, ``X[0] = start``, ``X[i + 1] = X[i] @ step_transform``.

    Args:
        start: start poses, shape (4, 4) or (..., 4, 4) broadcastable against the leading axes
            of ``steps``, mm.
        steps: sequences of ``(s, k, w)``, shape (..., T, 3): mm, rad, rad. T may be 0.

    Returns:
        Poses, shape (..., T + 1, 4, 4), mm; index 0 is the start pose.
    """
    start = _poses("start", start)
    steps = _last_axis("steps", steps, 3)
    if steps.ndim < 2:
        raise ValueError(f"steps must have shape (..., T, 3), got {steps.shape}")
    transforms = step_transform(steps)  # (..., T, 4, 4)
    lead = np.broadcast_shapes(start.shape[:-2], steps.shape[:-2])
    count = steps.shape[-2]
    poses = np.empty((*lead, count + 1, 4, 4))
    poses[..., 0, :, :] = start
    for i in range(count):
        poses[..., i + 1, :, :] = poses[..., i, :, :] @ transforms[..., i, :, :]
    return poses


def propagate(poses: ArrayLike, steps: ArrayLike) -> Array:
    """One step from many poses at once, ``poses @ step_transform(steps)`` (broadcast).

    Args:
        poses: poses, shape (..., 4, 4), mm.
        steps: ``(s, k, w)``, shape (..., 3) broadcastable against the poses: mm, rad, rad.

    Returns:
        Poses at the end of the steps, shape (..., 4, 4), mm.
    """
    return _poses("poses", poses) @ step_transform(steps)


def arc_points(pose: ArrayLike, steps: ArrayLike, fractions: ArrayLike) -> Array:
    """Intermediate poses along steps, ``pose @ exp(f * step_twist(steps))``.

    Args:
        pose: poses at the start of the steps, shape (4, 4) or (..., 4, 4) broadcastable
            against the leading axes of ``steps``, mm.
        steps: ``(s, k, w)``, shape (..., 3): mm, rad, rad.
        fractions: fractions ``f`` of the step, shape (F,), usually in [0, 1] (0 is the start
            pose, 1 the end of the step).

    Returns:
        Poses, shape (..., F, 4, 4), mm.
    """
    pose = _poses("pose", pose)
    fractions = np.asarray(fractions, dtype=np.float64)
    if fractions.ndim != 1:
        raise ValueError(f"fractions must have shape (F,), got {fractions.shape}")
    twists = step_twist(steps)[..., None, :] * fractions[:, None]  # (..., F, 6)
    return pose[..., None, :, :] @ lie.exp(twists)
