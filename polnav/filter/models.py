"""Measurement models shared by the EKF and the UKF.

Every model is built from one measurement and offers, for a nominal attitude ``q_nb``
(scalar-first tuple or array, body FRD to NED):

- ``z``: the measurement in the model's measurement space, ``R``: its covariance (invertible);
- ``predict(q)``: the predicted measurement ``h(q)``;
- ``jacobian(q)``: ``dh / d dtheta`` (``m x 3``) for the body-frame (right) attitude error
  ``q = q_hat (x) Exp(dtheta)``; the gyro bias does not enter any measurement;
- ``residual(a, b)``: ``a - b`` with angles wrapped to ``(-pi, pi]`` (works on stacks too);
- ``mean(zs, w)``: the weighted mean of predicted measurements (angles averaged as wrapped
  differences about the first one, so negative weights are fine);
- ``turning_cov(q, w, s2)``: ``R + s2 (H w)(H w).T``, the covariance of a measurement whose
  timestamp has the variance ``s2`` (s^2) while the body turns at ``w`` (rad/s, body): stamped
  ``dt`` off, it saw the attitude ``q (x) Exp(w dt)``, ``H w dt`` away in the measurement space.

Vector measurements (sun, gravity, magnetometer) are unit directions ``m`` in body against a
NED reference ``r``: ``h(q) = R(q).T r``. Their covariance may be rank 2 (only the tangent plane
of ``m`` carries information), so the model works in a 2-D tangent basis ``T`` (3x2, orthonormal,
perpendicular to the measured direction): ``z = T.T m = 0``, ``h(q) = T.T R(q).T r``,
``R = T.T C T`` (2x2, invertible, in the measurement space of :class:`VectorModel`: the
geodesic rotation from the prediction to the measurement, whose Jacobian is ``T.T``).

Euler measurements (ZYX): the derivative of (roll, pitch, yaw) with respect to a body-frame
rotation is the Euler kinematics matrix, ``roll: [1, sin(r) tan(p), cos(r) tan(p)]``,
``pitch: [0, cos(r), -sin(r)]``, ``yaw: [0, sin(r)/cos(p), cos(r)/cos(p)]``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from polnav.checks import array, number, vector
from polnav.errors import PolnavError
from polnav.filter.checks import vec3
from polnav.filter.quaternion import euler_zyx_s, rotate_inverse_s
from polnav.geometry import wrap_angle

__all__ = ["DOWN_NED", "EulerModel", "VectorModel", "gravity_model", "heading_model", "roll_pitch_model"]

TWO_PI = 2.0 * math.pi


def tangent_s(m):
    """Two unit vectors (tuples) ``t1, t2 = m x t1`` completing the unit ``m`` to a right-handed
    orthonormal frame: :func:`polnav.geometry.tangent_basis` on floats, for the per-step path."""
    mx, my, mz = m
    ax, ay, az = abs(mx), abs(my), abs(mz)
    # t1 = m x (the coordinate axis least aligned with m), normalized
    if ax <= ay and ax <= az:
        t1x, t1y, t1z = 0.0, mz, -my
    elif ay <= az:
        t1x, t1y, t1z = -mz, 0.0, mx
    else:
        t1x, t1y, t1z = my, -mx, 0.0
    n = math.sqrt(t1x * t1x + t1y * t1y + t1z * t1z)
    t1x, t1y, t1z = t1x / n, t1y / n, t1z / n
    return (t1x, t1y, t1z), (my * t1z - mz * t1y, mz * t1x - mx * t1z, mx * t1y - my * t1x)


def geodesic_s(q, m, r, t1, t2) -> tuple[float, float]:
    """:meth:`VectorModel.predict` on floats: ``T.T (angle(h, m) unit(h x m))`` with ``h = R(q).T
    r``, ``m`` the measured unit vector, ``T = [t1, t2]`` its tangent basis."""
    hx, hy, hz = rotate_inverse_s(q, r)
    mx, my, mz = m
    cx, cy, cz = hy * mz - hz * my, hz * mx - hx * mz, hx * my - hy * mx  # h x m
    s = math.sqrt(cx * cx + cy * cy + cz * cz)
    c = hx * mx + hy * my + hz * mz
    k = 1.0 if s < 1e-12 else math.atan2(s, c) / s
    ax, ay, az = t1
    bx, by, bz = t2
    return (k * (ax * cx + ay * cy + az * cz), k * (bx * cx + by * cy + bz * cz))


def euler_rows_s(q):
    """``(roll, pitch, yaw)`` of ``q`` and the Euler kinematics rows (module docstring; ``cos``
    of the pitch kept from 1e-6 of zero), as tuples: :meth:`EulerModel.predict_and_jacobian`."""
    e = euler_zyx_s(q)
    r, p = e[0], e[1]
    sr, cr = math.sin(r), math.cos(r)
    cp = math.cos(p)
    if abs(cp) < 1e-6:
        cp = math.copysign(1e-6, cp)
    tp = math.sin(p) / cp
    return e, ((1.0, sr * tp, cr * tp), (0.0, cr, -sr), (0.0, sr / cp, cr / cp))


def unit3_s(v) -> tuple[float, float, float]:
    """``v / |v|`` for a non-zero 3-sequence of floats, as a tuple."""
    x, y, z = v
    n = math.sqrt(x * x + y * y + z * z)
    return (x / n, y / n, z / n)


def tangent_cov_s(t1, t2, C) -> tuple[float, float, float]:
    """``T.T C T`` (2x2, symmetrized) for the tangent basis ``T = [t1, t2]`` and a 3x3 ``C``
    (indexed ``[i][j]``) on floats, as ``(r00, r01, r11)`` (the sums in numpy's order:
    ``(T.T C) T``)."""
    c0, c1, c2 = C[0], C[1], C[2]
    ax, ay, az = t1
    bx, by, bz = t2
    u0, u1, u2 = ax * c0[0] + ay * c1[0] + az * c2[0], ax * c0[1] + ay * c1[1] + az * c2[1], ax * c0[2] + ay * c1[2] + az * c2[2]
    v0, v1, v2 = bx * c0[0] + by * c1[0] + bz * c2[0], bx * c0[1] + by * c1[1] + bz * c2[1], bx * c0[2] + by * c1[2] + bz * c2[2]
    r00 = u0 * ax + u1 * ay + u2 * az
    r11 = v0 * bx + v1 * by + v2 * bz
    r01 = 0.5 * ((u0 * bx + u1 * by + u2 * bz) + (v0 * ax + v1 * ay + v2 * az))
    return r00, r01, r11


def _unit3_s(v, model: str, what: str, checked: bool = False) -> tuple[float, float, float]:
    """``v / |v|`` as a tuple of floats; errors name ``f"{model}: {what}"``. ``checked``: ``v``
    is already a finite non-zero 3-vector (a float64 array or a tuple of floats)."""
    if checked:
        return unit3_s(v.tolist() if type(v) is np.ndarray else v)
    x, y, z = vec3(v, f"{model}: {what}", finite=False).tolist()
    n = math.sqrt(x * x + y * y + z * z)
    if not math.isfinite(n):
        raise PolnavError(f"{model}: {what} must be finite, got {[x, y, z]}")
    if n == 0:
        raise PolnavError(f"{model}: {what} must not be the zero vector")
    return (x / n, y / n, z / n)


def _cov(c, shape: tuple[int, int], name: str) -> NDArray[np.float64]:
    """A finite covariance of ``shape``; its symmetric part is used."""
    if type(c) is not np.ndarray or c.dtype != np.float64:
        c = array(c, name)
    if c.shape != shape:
        c = np.atleast_2d(c)
        if c.shape != shape:
            raise PolnavError(f"{name} must be a {shape[0]}x{shape[1]} matrix, got shape {c.shape}")
    if not math.isfinite(float(c.sum())):
        raise PolnavError(f"{name} must be finite")
    return c


def _cov3_s(c, name: str):
    """A finite 3x3 covariance (:func:`_cov`) as nested lists of floats."""
    if type(c) is np.ndarray and c.dtype == np.float64 and c.shape == (3, 3):
        rows = c.tolist()
    else:
        rows = _cov(c, (3, 3), f"{name}: covariance").tolist()
    r0, r1, r2 = rows
    # the same test as _cov's (a sum that overflows counts as not finite)
    if not math.isfinite(sum(r0) + sum(r1) + sum(r2)):
        raise PolnavError(f"{name}: covariance must be finite")
    return rows


#: the measured value of every vector model (read-only, shared)
_Z2 = np.zeros(2)
_Z2.flags.writeable = False


class VectorModel:
    """A unit direction measured in body against its NED reference (see the module docstring).

    ``meas_body``, ``ref_ned``: 3-vectors (normalized here). ``cov_body``: 3x3 covariance of
    the measured *unit* vector (rad^2 in the tangent plane), full or rank 2.

    Measurement space: the rotation (a rotation vector, perpendicular to the measured direction
    ``m``, in the tangent basis ``T``) that takes the predicted direction ``h = R(q).T r`` onto
    ``m``: ``h(q) = T.T (angle(h, m) unit(h x m))``, measured value ``z = 0``. With
    ``q_true = q_hat (x) Exp(dtheta)``, ``R(q_hat).T r = Exp(dtheta) m``, so the residual
    ``z - h(q_hat)`` is the part of ``dtheta`` perpendicular to ``m`` *exactly* (not only to
    first order): ``H = T.T`` (null space: the rotation about ``m``, which a vector cannot
    observe). A tangent-plane noise ``n`` of the measured vector is the rotation ``m x n``, so
    ``R = J (T.T C T) J.T`` with ``J = T.T [m]x T`` (a quarter turn in the tangent plane).
    To first order this is the usual ``T.T (m - h)`` with ``H = T.T [h]x``, but the geodesic
    residual keeps a precise measurement after a large attitude error from over-correcting.
    """

    kind = "vector"
    dim = 2
    angles = None
    #: the compiled update's model code and angle indices (:func:`polnav.filter.propagation.ekf_update`)
    code = 0
    which_array = np.zeros(0, dtype=np.int64)
    which_array.flags.writeable = False  # (read-only like the Euler models': one compiled signature)

    __slots__ = ("R", "_H", "_m", "_r", "_rs", "_t", "params", "z")

    def __init__(self, meas_body, ref_ned, cov_body, name: str = "vector", *, checked: bool = False) -> None:
        """``checked``: the vectors are finite and non-zero and ``cov_body`` a finite 3x3 (float64
        array or nested lists), as an observation's type checked them: not checked again."""
        self._m = m = _unit3_s(meas_body, name, "measured body vector", checked)
        self._r = r = _unit3_s(ref_ned, name, "NED reference vector", checked)
        if checked:
            C = cov_body.tolist() if type(cov_body) is np.ndarray else cov_body
        else:
            C = _cov3_s(cov_body, name)
        self._t = (t1, t2) = tangent_s(m)
        #: ``[m, r, t1, t2]`` (12,), the model as the compiled update takes it
        self.params = np.array((*m, *r, *t1, *t2))
        self._H = None  # T.T as an array, built when asked for
        self.z = _Z2
        r00, r01, r11 = tangent_cov_s(t1, t2, C)
        tr = r00 + r11
        if not (r00 > 0 and r11 > 0 and r00 * r11 - r01 * r01 > 1e-10 * tr * tr):
            raise PolnavError(f"{name}: covariance is singular (or not positive) in the tangent plane of the measured vector")
        # J = [[0, -1], [1, 0]] (m x t1 = t2, m x t2 = -t1): J Rt J.T
        self.R = np.array(((r11, -r01), (-r01, r00)))
        self._rs = (r11, -r01, r00)  # R[0, 0], R[0, 1], R[1, 1] as floats (turning_cov)

    @property
    def m(self) -> NDArray[np.float64]:
        """The measured unit vector (body)."""
        return np.array(self._m)

    @property
    def r(self) -> NDArray[np.float64]:
        """The reference unit vector (NED)."""
        return np.array(self._r)

    def _Tt(self) -> NDArray[np.float64]:
        H = self._H
        if H is None:
            self._H = H = np.array(self._t)
        return H

    @property
    def T(self) -> NDArray[np.float64]:
        """The 3x2 tangent basis ``[t1, t2]`` of the measured vector."""
        return self._Tt().T.copy()

    @property
    def Tt(self) -> NDArray[np.float64]:
        return self._Tt().copy()

    def predict(self, q) -> NDArray[np.float64]:
        t1, t2 = self._t
        return np.array(geodesic_s(q, self._m, self._r, t1, t2))

    def predict_and_jacobian(self, q) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``h(q)`` and its Jacobian ``T.T`` (exact at the measurement; see the class)."""
        return self.predict(q), self._Tt()

    def jacobian(self, q) -> NDArray[np.float64]:
        return self._Tt()

    def turning_cov(self, q, w, s2: float) -> NDArray[np.float64]:
        """``R + s2 (T.T w)(T.T w).T`` (the module docstring; ``H = T.T`` at any ``q``)."""
        (ax, ay, az), (bx, by, bz) = self._t
        wx, wy, wz = w
        a = ax * wx + ay * wy + az * wz
        b = bx * wx + by * wy + bz * wz
        R00, R01, R11 = self._rs
        off = R01 + s2 * a * b
        return np.array(((R00 + s2 * a * a, off), (off, R11 + s2 * b * b)))

    #: ``a - b`` (no wrapping: the ufunc itself, one call less per update)
    residual = staticmethod(np.subtract)

    @staticmethod
    def mean(zs, w):
        return np.dot(w, zs)


_EULER_CONSTANTS: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}


def _euler_constants(which: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """An Euler model's ``angles`` mask and ``which`` as int64 (read-only, shared per ``which``)."""
    if not (0 < len(which) <= 3 and all(isinstance(i, (int, np.integer)) and 0 <= i < 3 for i in which)):
        raise PolnavError(f"Euler angle indices must be some of 0, 1, 2 (roll, pitch, yaw), got {which}")
    out = (np.ones(len(which), dtype=bool), np.array(which, dtype=np.int64))
    for a in out:
        a.flags.writeable = False
    _EULER_CONSTANTS[which] = out
    return out


class EulerModel:
    """Measured ZYX Euler angles (a subset of roll, pitch, yaw; radians), wrapped residuals.

    ``which``: indices into (roll, pitch, yaw), e.g. ``(2,)`` for heading, ``(0, 1)`` for
    roll/pitch. ``cov``: their covariance (rad^2).
    """

    kind = "euler"
    #: the compiled update's model code (:func:`polnav.filter.propagation.ekf_update`)
    code = 1
    __slots__ = ("R", "angles", "dim", "params", "which", "which_array", "z")

    def __init__(self, which: tuple[int, ...], values, cov, name: str = "euler", *, checked: bool = False) -> None:
        """``checked``: ``values`` are finite floats (a float64 array or a list) and ``cov`` a
        symmetric float64 array, as an observation's type checked them: not checked again."""
        self.which = which = tuple(int(i) for i in which)
        self.dim = d = len(which)
        if checked:  # wrap_angle on floats (the same arithmetic)
            self.z = np.array([(v + math.pi) % TWO_PI - math.pi for v in
                               (values.tolist() if type(values) is np.ndarray else values)])
            R = cov if type(cov) is np.ndarray else np.array(cov, dtype=np.float64)
        else:
            z = np.atleast_1d(array(values, f"{name}: angles"))
            if z.shape != (d,) or not np.all(np.isfinite(z)):
                raise PolnavError(f"{name}: expected {d} finite angle(s) in radians, got {z.tolist()}")
            self.z = wrap_angle(z)
            R = _cov(cov, (d, d), f"{name}: covariance")
            R = 0.5 * (R + R.T)
        r = R.tolist()
        if not (r[0][0] > 0 and (d == 1 or r[0][0] * r[1][1] - r[0][1] ** 2 > 0)):
            raise PolnavError(f"{name}: covariance must be positive definite")
        self.R = R
        self.angles, self.which_array = _EULER_CONSTANTS.get(which) or _euler_constants(which)
        #: the measured angles as the compiled update takes them
        self.params = self.z

    def predict(self, q) -> NDArray[np.float64]:
        e = euler_zyx_s(q)
        return np.array([e[i] for i in self.which])

    def predict_and_jacobian(self, q) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        e, rows = euler_rows_s(q)
        return np.array([e[i] for i in self.which]), np.array([rows[i] for i in self.which])

    def jacobian(self, q) -> NDArray[np.float64]:
        return self.predict_and_jacobian(q)[1]

    def turning_cov(self, q, w, s2: float) -> NDArray[np.float64]:
        """``R + s2 (H w)(H w).T`` (the module docstring): ``H w`` are the Euler angles' rates."""
        e_dot = self.jacobian(q) @ np.asarray(w, dtype=np.float64)
        return self.R + s2 * np.outer(e_dot, e_dot)

    @staticmethod
    def residual(a, b):
        return (np.subtract(a, b) + math.pi) % TWO_PI - math.pi

    @staticmethod
    def mean(zs, w):
        zs = np.atleast_2d(zs)
        z0 = zs[0]
        d = (zs - z0 + math.pi) % TWO_PI - math.pi
        return wrap_angle(z0 + np.dot(w, d))


def heading_model(heading_rad: float, sigma_rad: float) -> EulerModel:
    """Yaw (ZYX, from north toward east) with standard deviation ``sigma_rad``."""
    s = number(sigma_rad, "heading: sigma_rad", 0.0, lo_open=True)
    return EulerModel((2,), [heading_rad], [[s * s]], name="heading")


def roll_pitch_model(roll_rad: float, pitch_rad: float, cov) -> EulerModel:
    """Roll and pitch (ZYX) with their 2x2 covariance (rad^2)."""
    return EulerModel((0, 1), [roll_rad, pitch_rad], cov, name="roll_pitch")


#: down in NED
DOWN_NED = np.array([0.0, 0.0, 1.0])
_DOWN_S = (0.0, 0.0, 1.0)


def gravity_model(acc_m_s2, sigma_rad: float, *, checked: bool = False) -> VectorModel:
    """The accelerometer's gravity direction: at rest it reads the specific force
    ``f_body = R_nb.T [0, 0, -g]``, so ``-f / |f|`` is the body's view of NED down.
    ``sigma_rad``: the direction's standard deviation (isotropic in the tangent plane).
    ``checked``: ``acc_m_s2`` a finite non-zero 3-sequence of floats and ``sigma_rad > 0``."""
    if checked:
        ax, ay, az = acc_m_s2
        s2 = sigma_rad**2
        return VectorModel((-ax, -ay, -az), _DOWN_S, [[s2, 0.0, 0.0], [0.0, s2, 0.0], [0.0, 0.0, s2]],
                           name="gravity", checked=True)
    a = vector(acc_m_s2, 3, "gravity: acc_m_s2")
    s2 = number(sigma_rad, "gravity: sigma_rad", 0.0, lo_open=True) ** 2
    return VectorModel(-a, DOWN_NED, np.eye(3) * s2, name="gravity")
