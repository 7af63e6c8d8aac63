"""Multiplicative (error-state) EKF on :class:`filterpy.kalman.ExtendedKalmanFilter`.

Nominal state: the attitude ``q_nb`` (scalar-first Hamilton, body FRD to NED) and the gyro bias
``b`` (rad/s). filterpy holds the error state ``x = [dtheta (3), dbias (3)]`` (``dim_x=6``) and
its covariance ``P``. Error convention: right (body-frame) attitude error
``q = q_hat (x) Exp(dtheta)``, ``b = b_hat + dbias``.

Propagation over ``dt`` with the bias-corrected rate ``w = omega - b_hat`` (constant over the
step, integrated exactly: ``q_hat <- q_hat (x) Exp(w dt)``)::

    Phi = [[Exp(-w dt), -dt I],      Exp(-w dt) = R(w dt).T as a matrix
           [0,           I   ]]      (the exact -J_r(w dt) dt is taken as -dt I)

and ``Q`` from :meth:`polnav.filter.imu_noise.ImuNoise.discrete_q`. After each update the
error ``dtheta`` is injected into ``q_hat`` (and ``dbias`` into ``b_hat``) and reset to zero;
the covariance reset Jacobian ``I - [dtheta/2]x`` is taken as the identity.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from polnav.filter.backend import ZERO_ERROR, NominalState
from polnav.filter.imu_noise import ImuNoise
from polnav.filter.quaternion import exp_s, inverse_matrix_s, mul_s, normalize_s

__all__ = ["ErrorStateEKF"]

#: the flat indices of the attitude block F[:3, :3] of the 6x6 F
_F_ROT = np.array((0, 1, 2, 6, 7, 8, 12, 13, 14))
#: the flat indices of the attitude columns H[:, :3] of a 2x6 H
_H2_ATT = np.array((0, 1, 2, 6, 7, 8))


class _ErrorStateKF(ExtendedKalmanFilter):
    """filterpy's EKF on the error state, which is zero between steps (the error is injected into
    the nominal state after every update): ``F x`` is zero, so ``predict_x`` (filterpy's hook for
    a state propagation of one's own) has nothing to do and ``predict`` only moves ``P``."""

    def predict_x(self, u=0) -> None:
        pass


class ErrorStateEKF(NominalState):
    """The EKF backend of :class:`polnav.filter.AttitudeFilter` (use that class).

    ``update(model)`` fuses one measurement model (:mod:`polnav.filter.models`) and returns
    ``(nis, y, S)`` with the state already updated; :meth:`restore` undoes it (gating)."""

    kind = "ekf"

    def __init__(self, noise: ImuNoise) -> None:
        super().__init__()
        self.noise = noise
        self.kf = _ErrorStateKF(dim_x=6, dim_z=2)
        self.kf.x = ZERO_ERROR
        self._F = np.eye(6)
        self._F_flat = self._F.reshape(-1)  # a view
        self._F_dt = 0.0  # the dt of F's bias block (-dt I)
        self._Q = np.zeros((6, 6))
        self._H = {d: np.zeros((d, 6)) for d in (1, 2, 3)}
        self._H2_flat = self._H[2].reshape(-1)  # a view

    # -- propagation ------------------------------------------------------------------------
    def predict(self, omega, dt: float):
        """Propagate by ``dt`` seconds at the measured body rate ``omega`` (rad/s), held constant.
        Returns the step's body rotation ``Exp(w dt)`` (a quaternion tuple)."""
        ox, oy, oz = omega.tolist() if type(omega) is np.ndarray else (float(v) for v in omega)
        bx, by, bz = self.b.tolist()
        wx = (ox - bx) * dt
        wy = (oy - by) * dt
        wz = (oz - bz) * dt
        dq = exp_s(wx, wy, wz)
        self.q = normalize_s(mul_s(self.q, dq))
        F = self._F
        self._F_flat.put(_F_ROT, inverse_matrix_s(dq))  # Exp(-w dt) as a matrix
        if dt != self._F_dt:
            F[0, 3] = F[1, 4] = F[2, 5] = -dt
            self._F_dt = dt
        kf = self.kf
        kf.F = F
        kf.Q = self.noise.discrete_q(dt, self._Q, math.sqrt(wx * wx + wy * wy + wz * wz) / dt)
        # filterpy: P = F P F.T + Q (x stays zero)
        kf.predict()
        return dq

    # -- update -----------------------------------------------------------------------------
    def update(self, model):
        """Fuse ``model``; returns ``(nis, y, S)``. The state is updated and the error injected;
        call :meth:`restore` to undo (a rejected measurement)."""
        kf = self.kf
        self._saved = (self.q, self.b, kf.P)  # self._save(), inlined
        H = self._H[model.dim]  # the bias columns stay zero
        if model.kind == "vector":  # H[:, :3] = T.T from the model's tangent rows (floats)
            h = model.predict(self.q)
            t1, t2 = model._t
            self._H2_flat.put(_H2_ATT, t1 + t2)
        else:
            h, H3 = model.predict_and_jacobian(self.q)
            H[:, :3] = H3
        kf.update(model.z, lambda _x: H, lambda _x: h, R=model.R, residual=model.residual)
        y = kf.y
        if model.dim == 2:  # y @ SI @ y, in the same order, on floats
            y0, y1 = y.tolist()
            (s00, s01), (s10, s11) = kf.SI.tolist()
            nis = (y0 * s00 + y1 * s10) * y0 + (y0 * s01 + y1 * s11) * y1
        else:
            nis = float(y @ kf.SI @ y)
        self._inject()
        return nis, y, kf.S
