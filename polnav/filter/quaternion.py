"""Scalar quaternion kernels for the filter's per-step path, on plain Python floats (tuples),
where numpy's per-call overhead would dominate. Private to :mod:`polnav.filter`: array-level
rotations are scipy's ``Rotation`` (scalar-last unless ``scalar_first=True``) and
:mod:`polnav.geometry`.

Conventions (docs/conventions.md): scalar-first Hamilton ``(w, x, y, z)``; ``q_nb`` rotates
body (FRD) vectors to NED, ``v_ned = R(q_nb) v_body``; products compose like rotation matrices,
``R(p (x) q) = R(p) R(q)``; ``Exp(v)`` is the rotation by ``|v|`` about ``v / |v|``.
"""

from __future__ import annotations

import math

__all__: list[str] = []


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
    """``(roll, pitch, yaw)`` (rad, ZYX, yaw in (-pi, pi]) of a quaternion tuple."""
    w, x, y, z = q
    s = 2.0 * (w * y - x * z)
    s = 1.0 if s > 1.0 else (max(s, -1.0))
    return (
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(s),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )
