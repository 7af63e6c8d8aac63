"""Frames, rotations and directions (docs/conventions.md).

NED world, FRD body, OpenCV camera. ``R_nb`` maps body vectors to NED; Euler angles are
aerospace ZYX (``R_nb = Rz(yaw) @ Ry(pitch) @ Rx(roll)``); quaternions are scalar-first
Hamilton ``[w, x, y, z]``. Everything is vectorized over leading axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError

__all__ = ["R_BODY_CAMERA_UP", "STANDARD_GRAVITY_M_S2", "check_rotation", "direction_ned", "euler_zyx_from_quat", "euler_zyx_rate_matrix", "euler_zyx_to_matrix", "matrix_to_euler_zyx", "quat_from_euler_zyx", "rotate_about_axis", "tangent_basis", "unit", "wrap_angle", "wrap_angle_deg", "wrap_axial", "zenith_azimuth_ned"]

#: Default camera mounting: looking straight up, image +x along body forward.
R_BODY_CAMERA_UP = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])

#: Standard gravity (m/s^2), the one constant for every part of polnav.
STANDARD_GRAVITY_M_S2 = 9.80665


def wrap_angle(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Angles wrapped to ``[-pi, pi)`` (radians; for degrees use ``wrap_angle_deg``)."""
    return (np.asarray(angle_rad, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_angle_deg(angle_deg: ArrayLike) -> NDArray[np.float64]:
    """Angles wrapped to ``[-180, 180)`` degrees."""
    return (np.asarray(angle_deg, dtype=np.float64) + 180.0) % 360.0 - 180.0


def wrap_axial(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """An axial angle (modulo pi, as an AoP) into ``(-pi/2, pi/2]``."""
    return np.pi / 2 - np.mod(np.pi / 2 - np.asarray(angle_rad, dtype=np.float64), np.pi)


def tangent_basis(m: ArrayLike) -> NDArray[np.float64]:
    """Orthonormal tangent bases of unit vectors ``m`` (..., 3): shape (..., 3, 2), columns
    ``t1``, ``t2 = m x t1``, so that ``(m, t1, t2)`` is right-handed. ``t1`` is ``m`` crossed
    with the coordinate axis least aligned with it (continuous away from those switches)."""
    m = np.asarray(m, dtype=np.float64)
    k = np.argmin(np.abs(m), axis=-1)
    axis = np.eye(3)[k]
    t1 = np.cross(m, axis)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    return np.stack([t1, np.cross(m, t1)], axis=-1)


def unit(v: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """``v / |v|`` along ``axis``; zero vectors become NaN rather than a silent zero."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, np.nan)


def euler_zyx_to_matrix(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> NDArray:
    """``R_nb = Rz(yaw) Ry(pitch) Rx(roll)`` (aerospace ZYX), shape ``(..., 3, 3)``."""
    r, p, y = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (roll_rad, pitch_rad, yaw_rad)))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty(r.shape + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def matrix_to_euler_zyx(R_nb: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Inverse of :func:`euler_zyx_to_matrix`: ``(roll, pitch, yaw)`` in radians, yaw in (-pi, pi]."""
    R = np.asarray(R_nb, dtype=np.float64)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return roll, pitch, yaw


def euler_zyx_rate_matrix(roll_rad: ArrayLike, pitch_rad: ArrayLike) -> NDArray[np.float64]:
    """``W`` (..., 3, 3): body rates (or a small body-frame attitude error ``dtheta``, the right
    error ``q = q_hat (x) Exp(dtheta)``) to ZYX angle rates (errors) of roll, pitch, yaw,
    ``[[1, sr tp, cr tp], [0, cr, -sr], [0, sr/cp, cr/cp]]``; singular at pitch +-90 deg."""
    r, p = np.asarray(roll_rad, dtype=np.float64), np.asarray(pitch_rad, dtype=np.float64)
    sr, cr, tp, cp = np.sin(r), np.cos(r), np.tan(p), np.cos(p)
    z, o = np.zeros_like(sr), np.ones_like(sr)
    return np.stack([np.stack([o, sr * tp, cr * tp], -1), np.stack([z, cr, -sr], -1),
                     np.stack([z, sr / cp, cr / cp], -1)], -2)


def quat_from_euler_zyx(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """``q_nb`` (..., 4), scalar-first, ``w >= 0``, of ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)``
    (scipy's intrinsic ``"ZYX"``)."""
    r, p, y = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (roll_rad, pitch_rad, yaw_rad)))
    ypr = np.stack([y.ravel(), p.ravel(), r.ravel()], axis=-1)
    q = Rotation.from_euler("ZYX", ypr).as_quat(scalar_first=True)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(r.shape + (4,))


def euler_zyx_from_quat(q_nb: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """ZYX ``(roll, pitch, yaw)`` in radians of scalar-first ``q_nb`` (..., 4); yaw in (-pi, pi]."""
    q = np.asarray(q_nb, dtype=np.float64)
    ypr = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_euler("ZYX")
    shape = q.shape[:-1]
    return ypr[:, 2].reshape(shape), ypr[:, 1].reshape(shape), ypr[:, 0].reshape(shape)


def direction_ned(zenith_rad: ArrayLike, azimuth_rad: ArrayLike) -> NDArray[np.float64]:
    """Unit vector in NED from zenith angle and azimuth (from north toward east):
    ``[sin z cos a, sin z sin a, -cos z]``."""
    z, a = np.broadcast_arrays(np.asarray(zenith_rad, float), np.asarray(azimuth_rad, float))
    sz = np.sin(z)
    return np.stack([sz * np.cos(a), sz * np.sin(a), -np.cos(z)], axis=-1)


def zenith_azimuth_ned(d_ned: ArrayLike) -> tuple[NDArray, NDArray]:
    """Zenith angle (0..pi) and azimuth (0..2pi, from north toward east) of NED vectors."""
    d = unit(d_ned)
    zen = np.arccos(np.clip(-d[..., 2], -1.0, 1.0))
    az = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * np.pi)
    return zen, az


def rotate_about_axis(v: ArrayLike, axis: ArrayLike, angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues: rotate vectors ``v`` about unit ``axis`` by ``angle`` (right hand), broadcast."""
    v = np.asarray(v, float)
    k = np.asarray(axis, float)
    a = np.asarray(angle_rad, float)[..., None]
    c, s = np.cos(a), np.sin(a)
    kdotv = np.sum(k * v, axis=-1, keepdims=True)
    return v * c + np.cross(k, v) * s + k * kdotv * (1 - c)


def check_rotation(R: ArrayLike, name: str = "rotation", tol: float = 1e-6) -> NDArray[np.float64]:
    """Return ``R`` as a float 3x3 array, or raise :class:`PolnavError` if it is not a proper rotation."""
    try:
        R = np.asarray(R, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise PolnavError(f"{name} must be a 3x3 matrix of numbers") from None
    if R.shape != (3, 3):
        raise PolnavError(f"{name} must be a 3x3 matrix, got shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise PolnavError(f"{name} has non-finite entries")
    # entries of a rotation are within [-1, 1]: checked first, so the products below cannot overflow
    if np.abs(R).max() > 1.0 + tol or np.abs(R @ R.T - np.eye(3)).max() > tol or np.linalg.det(R) < 0:
        raise PolnavError(f"{name} is not a proper rotation (orthonormal, det +1): {R.tolist()}")
    return R
