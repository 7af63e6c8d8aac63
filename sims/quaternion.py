"""Scalar-first Hamilton quaternions ``[w, x, y, z]`` on arrays for the benchmarks' scoring
(docs/conventions.md): NaN rows (a lost optical truth, a filter not yet started) stay NaN,
where scipy's ``Rotation`` refuses them. ``R(p (x) q) = R(p) @ R(q)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.geometry import matrix_to_euler_zyx

__all__ = ["conjugate", "from_rotvec", "multiply", "normalize", "rotate_inverse", "to_euler_zyx", "to_matrix",
           "to_rotvec"]

_SMALL = 1e-8


def _q(q: ArrayLike) -> NDArray[np.float64]:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions have 4 components [w, x, y, z], got shape {q.shape}")
    return q


def multiply(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``p (x) q`` (scalar-first), broadcast over leading axes."""
    p, q = _q(p), _q(q)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """``[w, -x, -y, -z]``: the inverse rotation of a unit quaternion."""
    q = _q(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion with a non-negative scalar part (the canonical sign)."""
    q = _q(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def from_rotvec(v: ArrayLike) -> NDArray[np.float64]:
    """Exponential map ``Exp(v)``: rotation by ``|v|`` radians about ``v / |v|``."""
    v = np.asarray(v, dtype=np.float64)
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * th
    small = th < _SMALL
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(small, 0.5 - th * th / 48.0, np.sin(half) / np.where(small, 1.0, th))
    return np.concatenate([np.cos(half), k * v], axis=-1)


def to_rotvec(q: ArrayLike) -> NDArray[np.float64]:
    """Logarithm map ``Log(q)``: the rotation vector (norm in ``[0, pi]``) of a unit quaternion."""
    q = _q(q)
    q = np.where(q[..., :1] < 0, -q, q)
    w = q[..., :1]
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    th = 2.0 * np.arctan2(s, w)
    small = s < _SMALL
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(small, 2.0 / w, th / np.where(small, 1.0, s))
    return k * v


def to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """``R_nb`` (shape ``(..., 3, 3)``) of the unit quaternion ``q_nb``: ``v_ned = R @ v_body``."""
    q = _q(q)
    if q.shape == (4,):  # one quaternion: the same formulas on floats (no per-element numpy calls)
        w, x, y, z = q.tolist()
        return np.array((
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        ))
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def to_euler_zyx(q: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """``(roll, pitch, yaw)`` in radians of ``q_nb`` (yaw from north toward east, in (-pi, pi])."""
    return matrix_to_euler_zyx(to_matrix(q))


def rotate_inverse(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """``R(q).T @ v`` (NED to body for ``q_nb``), broadcast."""
    return np.einsum("...ji,...j->...i", to_matrix(q), np.asarray(v, dtype=np.float64))
