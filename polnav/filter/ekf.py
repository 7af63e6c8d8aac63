"""Multiplicative (error-state) EKF on filterpy's :class:`filterpy.kalman.KalmanFilter`.

Nominal state: the attitude ``q_nb`` (scalar-first Hamilton, body FRD to NED), the gyro bias
``b`` (rad/s) and, when estimated, the gyro correction ``C`` (:mod:`polnav.filter.backend`).
filterpy holds the error state ``x = [dtheta (3), dbias (3)(, dC (9))]`` (``dim_x`` 6 or 15)
and its covariance ``P``. Error convention: right (body-frame) attitude error
``q = q_hat (x) Exp(dtheta)``, ``b = b_hat + dbias``, ``C = C_hat + dC``.

Propagation over ``dt`` with the corrected rate ``w = (I + C_hat) u``, ``u = omega - b_hat``
(constant over the step, integrated exactly: ``q_hat <- q_hat (x) Exp(w dt)``); the rate error
is ``dw = dC u - (I + C_hat) dbias``, so::

    Phi = [[Exp(-w dt), -dt (I + C_hat), dt U],    Exp(-w dt) = R(w dt).T as a matrix
           [0,           I,              0   ],    U = the 3x9 of dC -> dC u (row i: u at 3i..3i+2)
           [0,           0,              I   ]]    (the exact J_r(w dt) dt is taken as dt I)

and ``Q`` from :meth:`polnav.filter.imu_noise.ImuNoise.discrete_q`. After each update the
error ``dtheta`` is injected into ``q_hat`` (and ``dbias`` into ``b_hat``) and reset to zero;
the covariance reset Jacobian ``I - [dtheta/2]x`` is taken as the identity.

filterpy's linear ``KalmanFilter`` rather than its ``ExtendedKalmanFilter``: the error state is
zero at every update, so the error-state update is the linear update ``x = K (z - h(q_hat))``
with ``H`` (``KalmanFilter.update(y, R, H)``, Joseph form); its ``inv`` hook takes the
closed-form inverse of the small innovation covariance (docs/filter.md). :meth:`ErrorStateEKF.fuse`
runs the same update, gate and injection compiled (:func:`polnav.filter.propagation.ekf_update`);
filterpy's stays the reference (``compiled_update = False``) that the tests compare it with.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from polnav.filter.backend import NominalState, inv_small
from polnav.filter.compiled import kernels
from polnav.filter.imu_noise import ImuNoise
from polnav.filter.quaternion import exp_s, inverse_matrix_s, mul_s, normalize_s

__all__ = ["ErrorStateEKF"]


def _flat(n: int, cells) -> np.ndarray:
    """The flat indices of the ``(row, column)`` cells of an n-column matrix."""
    return np.array([r * n + c for r, c in cells])


#: the cells of F's attitude rows: the attitude block, the bias block, the sensitivity block
_ROT = [(i, j) for i in range(3) for j in range(3)]
_BIAS = [(i, 3 + j) for i in range(3) for j in range(3)]
_SENS = [(i, 6 + 3 * i + j) for i in range(3) for j in range(3)]


class _Kf(KalmanFilter):
    """filterpy's linear filter with its update's formulas in the same order, without the copies
    it keeps for inspection (``z``, ``x_post``, ``P_post``: a deepcopy and two copies, a tenth
    of the update's time). ``R`` and ``H`` are required."""

    def update(self, z, R=None, H=None) -> None:
        self._log_likelihood = self._likelihood = self._mahalanobis = None
        self.y = z - np.dot(H, self.x)
        PHT = np.dot(self.P, H.T)
        self.S = np.dot(H, PHT) + R
        self.SI = self.inv(self.S)
        self.K = np.dot(PHT, self.SI)
        self.x = self.x + np.dot(self.K, self.y)
        I_KH = self._I - np.dot(self.K, H)
        self.P = np.dot(np.dot(I_KH, self.P), I_KH.T) + np.dot(np.dot(self.K, R), self.K.T)


class ErrorStateEKF(NominalState):
    """The EKF backend of :class:`polnav.filter.AttitudeFilter` (use that class).

    ``update(model)`` fuses one measurement model (:mod:`polnav.filter.models`) and returns
    ``(nis, y, S)`` with the state already updated; :meth:`restore` undoes it (gating)."""

    kind = "ekf"

    def __init__(self, noise: ImuNoise, n: int = 6) -> None:
        super().__init__(n)
        self.noise = noise
        self.kf = _Kf(dim_x=n, dim_z=2)
        self.kf.inv = inv_small
        self.kf.x = self.zero
        self._F = np.eye(n)
        self._F_flat = self._F.reshape(-1)  # a view
        self._F_rot = _flat(n, _ROT)
        self._F_all = _flat(n, _ROT + _BIAS + _SENS)  # the 15-state F's attitude rows
        self._F_dt = 0.0  # the dt of the 6-state F's bias block (-dt I)
        self._Q = np.zeros((n, n))
        self._Q_dt = 0.0  # the dt of the sensitivity block of Q
        self._H = {d: np.zeros((d, n)) for d in (1, 2, 3)}
        self._H2_flat = self._H[2].reshape(-1)  # a view
        self._H2_att = _flat(n, [(i, j) for i in range(2) for j in range(3)])
        self._noise = self.noise_terms()
        #: whether :meth:`fuse` takes the compiled update (False: filterpy's, the reference)
        self.compiled_update = True
        self._out = np.zeros(7)

    # -- propagation ------------------------------------------------------------------------
    def predict(self, omega, dt: float):
        """Propagate by ``dt`` seconds at the measured body rate ``omega`` (rad/s), held constant.
        Returns the step's body rotation ``Exp(w dt)`` (a quaternion tuple)."""
        ox, oy, oz = omega.tolist() if type(omega) is np.ndarray else (float(v) for v in omega)
        bx, by, bz = self.b.tolist()
        ux, uy, uz = (ox - bx) * dt, (oy - by) * dt, (oz - bz) * dt  # u dt
        F = self._F
        kf = self.kf
        if self.n == 6:
            self.w = (ux / dt, uy / dt, uz / dt)
            dq = exp_s(ux, uy, uz)
            self._F_flat.put(self._F_rot, inverse_matrix_s(dq))  # Exp(-w dt) as a matrix
            if dt != self._F_dt:
                F[0, 3] = F[1, 4] = F[2, 5] = -dt
                self._F_dt = dt
            kf.Q = self.noise.discrete_q(dt, self._Q, math.sqrt(ux * ux + uy * uy + uz * uz) / dt)
        else:
            # corrected_rate_s inlined: w dt = (I + C) u dt
            c0, c1, c2, c3, c4, c5, c6, c7, c8 = self.c
            wx, wy, wz = ux + c0 * ux + c1 * uy + c2 * uz, uy + c3 * ux + c4 * uy + c5 * uz, uz + c6 * ux + c7 * uy + c8 * uz
            self.w = (wx / dt, wy / dt, wz / dt)
            dq = exp_s(wx, wy, wz)
            m = -dt
            self._F_flat.put(self._F_all, inverse_matrix_s(dq) + (
                m * (1.0 + c0), m * c1, m * c2, m * c3, m * (1.0 + c4), m * c5, m * c6, m * c7, m * (1.0 + c8),
                ux, uy, uz, ux, uy, uz, ux, uy, uz))
            if dt != self._Q_dt:
                self.noise.discrete_q(dt, self._Q)
                self._Q_dt = dt
            kf.Q = self._Q
        self.q = normalize_s(mul_s(self.q, dq))
        kf.F = F
        # filterpy: x = F x (zero), P = F P F.T + Q
        kf.predict()
        return dq

    def run(self, x: np.ndarray, P: np.ndarray, t0: float, ts: np.ndarray, ws: np.ndarray, rows: tuple,
            gravity: tuple) -> tuple[int, int, int]:
        """:func:`polnav.filter.propagation.ekf_run` (see :meth:`NominalState.predict_block`)."""
        return kernels().ekf_run(x, P, t0, ts, ws, self._noise, *rows, *gravity)

    # -- update -----------------------------------------------------------------------------
    def fuse(self, model, s2: float, threshold: float) -> tuple[float, float, bool, list, list]:
        """:meth:`NominalState.fuse` compiled (:func:`polnav.filter.propagation.ekf_update`; the
        same to rounding, docs/filter.md), or filterpy's with ``compiled_update = False``."""
        if not self.compiled_update:
            return super().fuse(model, s2, threshold)
        x = np.array((*self.q, *self.b.tolist(), *self.c))
        out = self._out
        P = kernels().ekf_update(x, self.kf.P, np.array(self.w), s2, threshold, model.code, model.params,
                                 model.which_array, model.R, out)
        nis, ratio, accepted, y0, y1, s0, s1 = out.tolist()
        if accepted:
            self.set_nominal(x, P)
        if model.dim == 2:
            return nis, ratio, bool(accepted), [y0, y1], [s0, s1]
        return nis, ratio, bool(accepted), [y0], [s0]

    def update(self, model, R=None):
        """Fuse ``model`` (with the covariance ``R``, default ``model.R``); returns
        ``(nis, y, S)``. The state is updated and the error injected; call :meth:`restore` to
        undo (a rejected measurement)."""
        kf = self.kf
        self._saved = (self.q, self.b, self.c, kf.P)  # self._save(), inlined
        H = self._H[model.dim]  # the bias columns stay zero
        if model.kind == "vector":  # H[:, :3] = T.T from the model's tangent rows (floats)
            h = model.predict(self.q)
            t1, t2 = model._t
            self._H2_flat.put(self._H2_att, t1 + t2)
        else:
            h, H3 = model.predict_and_jacobian(self.q)
            H[:, :3] = H3
        # the error-state update: the residual z - h(q_hat) is the measurement of x (zero)
        kf.update(model.residual(model.z, h), R=model.R if R is None else R, H=H)
        y = kf.y
        if model.dim == 2:  # y @ SI @ y, in the same order, on floats
            y0, y1 = y.tolist()
            (s00, s01), (s10, s11) = kf.SI.tolist()
            nis = (y0 * s00 + y1 * s10) * y0 + (y0 * s01 + y1 * s11) * y1
        else:
            nis = float(y @ kf.SI @ y)
        self._inject()
        return nis, y, kf.S
