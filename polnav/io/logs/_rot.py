"""Vectorized ZYX Euler <-> scalar-first quaternion (q_nb, body -> NED), docs/conventions.md."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def euler_to_quat(roll, pitch, yaw) -> NDArray[np.float64]:
    """``q_nb`` (N, 4) of ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)``, with ``w >= 0``."""
    r, p, y = (np.asarray(a, dtype=np.float64) / 2.0 for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    q = np.stack([cr * cp * cy + sr * sp * sy,
                  sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy,
                  cr * cp * sy - sr * sp * cy], axis=-1)
    return canonical(q)


def canonical(q) -> NDArray[np.float64]:
    """Unit quaternions with ``w >= 0`` (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_euler(q) -> tuple[NDArray, NDArray, NDArray]:
    """ZYX roll [-pi, pi], pitch [-pi/2, pi/2], yaw [-pi, pi] of unit ``q_nb`` (N, 4)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_pi(a) -> NDArray[np.float64]:
    a = np.asarray(a, dtype=np.float64)
    return (a + np.pi) % (2 * np.pi) - np.pi
