"""Vectorised rotation helpers: batched quaternion <-> matrix conversions and SLERP.

Quaternions are ``[w, x, y, z]`` (same convention as :mod:`pipeline.geometry.transforms`), unit norm.
All functions are pure numpy, float64, and accept stacks with arbitrary leading dimensions.
"""

from __future__ import annotations

import numpy as np

# Below this angle between two quaternions (radians on the 4-sphere) sin(theta) is so small that the SLERP
# weights lose precision; normalised linear interpolation is then exact to float64 rounding.
_SLERP_LINEAR_THRESHOLD = 1e-8


def quats_wxyz_to_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` ``[w, x, y, z]`` (normalised first).

    Batched version of :func:`pipeline.geometry.transforms.quat_wxyz_to_matrix`.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrices_to_quats_wxyz(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` ``[w, x, y, z]`` with ``w >= 0`` for rotation matrices ``(..., 3, 3)``.

    Batched Shepperd's method (the largest of the four candidate components picks the formula), matching
    :func:`pipeline.geometry.transforms.matrix_to_quat_wxyz`.
    """
    m = np.asarray(rot, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # 4*c^2 for c = w, x, y, z respectively; the largest is the numerically safest divisor.
    cand = np.stack(
        [1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], axis=-1
    )
    pick = np.argmax(cand, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(cand, pick[..., None], axis=-1)[..., 0], 0.0))
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s01, s02, s12 = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    options = np.stack(
        [
            np.stack([0.25 * s, d21 / s, d02 / s, d10 / s], axis=-1),
            np.stack([d21 / s, 0.25 * s, s01 / s, s02 / s], axis=-1),
            np.stack([d02 / s, s01 / s, 0.25 * s, s12 / s], axis=-1),
            np.stack([d10 / s, s02 / s, s12 / s, 0.25 * s], axis=-1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(options, pick[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation between unit quaternions ``[w, x, y, z]``.

    ``q0``, ``q1``: ``(..., 4)``; ``t``: scalar or ``(...)``, 0 gives ``q0`` and 1 gives ``q1``. The shorter
    arc is used (``q1`` is negated when ``q0 . q1 < 0``, since ``q`` and ``-q`` are the same rotation), so
    the rotation angle of ``q0^-1 q(t)`` is ``t`` times the angle of ``q0^-1 q1``. Returns unit quaternions.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    # Angle between q0 and q1 on the 4-sphere; the atan2 form stays accurate for nearly equal quaternions,
    # where arccos(dot) loses half the significant digits.
    theta = 2.0 * np.arctan2(
        np.linalg.norm(q0 - q1, axis=-1, keepdims=True), np.linalg.norm(q0 + q1, axis=-1, keepdims=True)
    )
    sin_theta = np.sin(theta)
    small = theta < _SLERP_LINEAR_THRESHOLD
    safe_sin = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe_sin)
    w1 = np.where(small, t, np.sin(t * theta) / safe_sin)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)
