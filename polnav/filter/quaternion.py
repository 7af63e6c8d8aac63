"""Quaternion maths for the attitude filter, in numpy (no ``scipy`` ``Rotation`` in the hot path).

Conventions (CONVENTIONS.md): quaternions are scalar-first Hamilton ``[w, x, y, z]``; ``q_nb``
rotates body (FRD) vectors to NED, ``v_ned = R(q_nb) @ v_body``. Products compose like
rotation matrices: ``R(p (x) q) = R(p) @ R(q)``. ``scipy.spatial.transform.Rotation`` is
scalar-last; convert with ``q[..., [1, 2, 3, 0]]`` when comparing.

The public functions are vectorized over leading axes. The ``*_s`` functions are scalar fast
paths on plain Python floats (tuples), used per step by the filters where numpy's per-call
overhead would dominate.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.geometry import euler_zyx_to_matrix, matrix_to_euler_zyx

__all__ = [
    "conjugate",
    "from_euler_zyx",
    "from_matrix",
    "from_rotvec",
    "integrate",
    "multiply",
    "normalize",
    "rotate",
    "rotate_inverse",
    "to_euler_zyx",
    "to_matrix",
    "to_rotvec",
]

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


def from_matrix(R: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (non-negative scalar part) of rotation matrices, Shepperd's method:
    the largest of ``w, x, y, z`` is taken from the diagonal, the others from off-diagonal sums."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices are 3x3, got shape {R.shape}")
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cand = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], axis=-1)
    i = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # case w largest
    r = {
        "w": np.sqrt(np.maximum(1 + tr, 0.0)),
        "x": np.sqrt(np.maximum(1 + 2 * R[..., 0, 0] - tr, 0.0)),
        "y": np.sqrt(np.maximum(1 + 2 * R[..., 1, 1] - tr, 0.0)),
        "z": np.sqrt(np.maximum(1 + 2 * R[..., 2, 2] - tr, 0.0)),
    }
    d21 = R[..., 2, 1] - R[..., 1, 2]
    d02 = R[..., 0, 2] - R[..., 2, 0]
    d10 = R[..., 1, 0] - R[..., 0, 1]
    s01 = R[..., 0, 1] + R[..., 1, 0]
    s02 = R[..., 0, 2] + R[..., 2, 0]
    s12 = R[..., 1, 2] + R[..., 2, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        cw = np.stack([r["w"], d21 / r["w"], d02 / r["w"], d10 / r["w"]], -1)
        cx = np.stack([d21 / r["x"], r["x"], s01 / r["x"], s02 / r["x"]], -1)
        cy = np.stack([d02 / r["y"], s01 / r["y"], r["y"], s12 / r["y"]], -1)
        cz = np.stack([d10 / r["z"], s02 / r["z"], s12 / r["z"], r["z"]], -1)
    sel = i[..., None]
    q = np.where(sel == 0, cw, np.where(sel == 1, cx, np.where(sel == 2, cy, cz))) * 0.5
    return normalize(q)


def from_euler_zyx(roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """``q_nb`` of aerospace ZYX Euler angles (``R_nb = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    return from_matrix(euler_zyx_to_matrix(roll_rad, pitch_rad, yaw_rad))


def to_euler_zyx(q: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """``(roll, pitch, yaw)`` in radians of ``q_nb`` (yaw from north toward east, in (-pi, pi])."""
    return matrix_to_euler_zyx(to_matrix(q))


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """``R(q) @ v`` (body to NED for ``q_nb``), broadcast."""
    return np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v, dtype=np.float64))


def rotate_inverse(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """``R(q).T @ v`` (NED to body for ``q_nb``), broadcast."""
    return np.einsum("...ji,...j->...i", to_matrix(q), np.asarray(v, dtype=np.float64))


def integrate(q: ArrayLike, omega_rad_s: ArrayLike, dt: ArrayLike) -> NDArray[np.float64]:
    """Attitude after ``dt`` seconds at the constant body rate ``omega`` (rad/s, FRD), exactly:
    ``q (x) Exp(omega dt)`` (a body-frame rate multiplies on the right), renormalized."""
    dt = np.asarray(dt, dtype=np.float64)[..., None]
    return normalize(multiply(q, from_rotvec(np.asarray(omega_rad_s, dtype=np.float64) * dt)))


# --------------------------------------------------------------------------------------------
# scalar fast paths on Python floats (per filter step)


def mul_s(p, q):
    """Hamilton product of two 4-sequences of floats, as a tuple."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def conjugate_s(q):
    """``[w, -x, -y, -z]`` of a quaternion tuple: the inverse rotation of a unit one."""
    return (q[0], -q[1], -q[2], -q[3])


def angle_s(q) -> float:
    """The rotation angle (rad, in ``[0, pi]``) of a unit quaternion tuple: ``|Log(q)|``."""
    x, y, z = log_s(q)
    return math.sqrt(x * x + y * y + z * z)


def exp_s(x: float, y: float, z: float):
    """``Exp([x, y, z])`` as a tuple ``(w, x, y, z)``."""
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        k = 0.5 - th2 / 48.0
        return (1.0 - th2 / 8.0, k * x, k * y, k * z)
    th = math.sqrt(th2)
    k = math.sin(0.5 * th) / th
    return (math.cos(0.5 * th), k * x, k * y, k * z)


def log_s(q):
    """``Log(q)`` of a unit quaternion tuple, as a tuple ``(x, y, z)`` (norm <= pi)."""
    w, x, y, z = q
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-8:
        k = 2.0 / w
    else:
        k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)


def normalize_s(q):
    """Unit quaternion tuple with a non-negative scalar part."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def rotate_inverse_s(q, v):
    """``R(q).T @ v`` for a quaternion tuple and a 3-sequence, as a tuple."""
    w, x, y, z = q
    vx, vy, vz = v
    # v' = v + 2 u x (u x v - w v) with u = -(x, y, z) (the conjugate)
    ux, uy, uz = -x, -y, -z
    tx = uy * vz - uz * vy + w * vx
    ty = uz * vx - ux * vz + w * vy
    tz = ux * vy - uy * vx + w * vz
    return (
        vx + 2.0 * (uy * tz - uz * ty),
        vy + 2.0 * (uz * tx - ux * tz),
        vz + 2.0 * (ux * ty - uy * tx),
    )


def inverse_matrix_s(q):
    """``R(q).T`` of a unit quaternion tuple, row-major, as a 9-tuple of floats."""
    w, x, y, z = q
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y),
        2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x),
        2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y),
    )


def matvec_s(M, v):
    """``M @ v`` for a row-major 9-tuple ``M`` and a 3-sequence ``v``, as a tuple."""
    vx, vy, vz = v
    return (M[0] * vx + M[1] * vy + M[2] * vz, M[3] * vx + M[4] * vy + M[5] * vz, M[6] * vx + M[7] * vy + M[8] * vz)


def euler_zyx_s(q):
    """``(roll, pitch, yaw)`` of a quaternion tuple (same as :func:`to_euler_zyx`)."""
    w, x, y, z = q
    s = 2.0 * (w * y - x * z)
    s = 1.0 if s > 1.0 else (max(s, -1.0))
    return (
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(s),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )
