"""The dynamics of the stage-2 optimizer: each pose follows from the one before by its step.

``log(X[i+1]^-1 X[i] exp(twist(u_i))) = 0`` (mm, rad), 6 equalities per step, with their
Jacobians for the optimizer's pose increments (:mod:`~ribbonplan.planning.terms.variables`). The
optimizer re-integrates the poses after every step, so the residual is zero at every iterate
and the QP keeps the linear model as hard rows.
"""

from __future__ import annotations

import numpy as np

from ribbonplan import lie
from ribbonplan.kinematics import step_transform, step_twist
from ribbonplan.planning.terms.linearization import Linearization, linearization_of, sparse_entries
from ribbonplan.planning.terms.variables import Iterate, Layout, local_frames

__all__ = ["Dynamics", "dynamics_jacobians", "dynamics_residual"]

# (6, 3) map from (s, k, w) to the body twist (rho, phi) = (s, 0, 0, w, 0, k).
_STEP_MAP = np.zeros((6, 3))
_STEP_MAP[0, 0], _STEP_MAP[5, 1], _STEP_MAP[3, 2] = 1.0, 1.0, 1.0


def dynamics_residual(poses: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """(T, 6) residuals ``log(X[i+1]^-1 X[i] exp(twist(u_i)))`` (mm, rad) of poses (T+1, 4, 4)
    and steps (T, 3)."""
    return _residual(poses[:-1], poses[1:], steps)


def dynamics_jacobians(
    poses: np.ndarray, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jacobians of :func:`dynamics_residual` for world-frame left increments
    ``X_i <- exp(xi_i) X_i``.

    With ``G = X_i exp(twist(u_i))`` and the residual ``r0``:
    ``dr/dxi_i = J_r^-1(r0) Ad(G^-1)``, ``dr/dxi_{i+1} = -J_r^-1(r0) Ad(G^-1)`` and
    ``dr/du_i = J_r^-1(r0) J_r(twist(u_i)) B`` (B the map (s, k, w) -> twist).

    Returns:
        ``(J_prev (T, 6, 6), J_next (T, 6, 6), J_u (T, 6, 3))``.
    """
    _, prev, nxt, du = _residual_and_jacobians(poses[:-1], poses[1:], steps)
    return prev, nxt, du


def _residual(before: np.ndarray, after: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """(N, 6) residuals of N steps (N, 3) from poses ``before`` to poses ``after`` (N, 4, 4)."""
    ends = before @ step_transform(steps)
    return lie.log(lie.inverse(after) @ ends)


def _residual_and_jacobians(
    before: np.ndarray, after: np.ndarray, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_residual` (N, 6) and the Jacobians of :func:`dynamics_jacobians` for N steps."""
    ends = before @ step_transform(steps)
    residual = lie.log(lie.inverse(after) @ ends)
    inverse_jacobian = lie.se3_right_jacobian_inverse(residual)
    pose_block = inverse_jacobian @ lie.adjoint(lie.inverse(ends))
    step_block = inverse_jacobian @ lie.se3_right_jacobian(step_twist(steps)) @ _STEP_MAP
    return residual, pose_block, -pose_block, step_block


class Dynamics:
    """Equalities ``log(X[i+1]^-1 X[i] exp(twist(u_i))) = 0``, 6 per step (mm, rad)."""

    name = "dynamics"
    equality = True
    #: A hard constraint of the QP: the optimizer re-integrates the poses after every step,
    #: so the residual is zero at every iterate and its linearisation is kept exactly.
    hard = True

    def __init__(self, layout: Layout) -> None:
        """Dynamics of the active ribbons of ``layout``."""
        self.layout = layout

    def value(self, iterate: Iterate) -> np.ndarray:
        """(6 sum T,) residuals of the active ribbons, ribbon after ribbon."""
        before, after, steps, _, _, _ = self._stacked(iterate)
        return _residual(before, after, steps).ravel()

    def convexify(self, iterate: Iterate) -> Linearization:
        """The residuals' linearisation in the local pose increments and the steps (all
        active ribbons' steps in one batch)."""
        before, after, steps, prev_base, next_base, step_base = self._stacked(iterate)
        residual, prev, nxt, du = _residual_and_jacobians(before, after, steps)
        first = 6 * np.arange(len(steps))
        parts = [
            sparse_entries(first, prev_base, prev @ local_frames(before[:, :3, 3])),
            sparse_entries(first, next_base, nxt @ local_frames(after[:, :3, 3])),
            sparse_entries(first, step_base, du),
        ]
        return linearization_of(parts, residual.ravel(), None, None, True)

    def _stacked(self, iterate: Iterate) -> tuple[np.ndarray, ...]:
        """The active ribbons' steps in one batch of N: poses before and after each step
        (N, 4, 4), the steps (N, 3), and the first columns (N,) of the increments of the
        poses before and after it and of the step (-1: fixed)."""
        ribbons, layout = self.layout.ribbons(), self.layout
        if not ribbons:
            empty = np.zeros(0, dtype=np.int64)
            return np.zeros((0, 4, 4)), np.zeros((0, 4, 4)), np.zeros((0, 3)), empty, empty, empty
        return (
            np.concatenate([iterate.poses[r][:-1] for r in ribbons]),
            np.concatenate([iterate.poses[r][1:] for r in ribbons]),
            np.concatenate([iterate.steps[r] for r in ribbons]),
            np.concatenate([layout.pose_base[r][:-1] for r in ribbons]),
            np.concatenate([layout.pose_base[r][1:] for r in ribbons]),
            np.concatenate([layout.step_base[r] for r in ribbons]),
        )
