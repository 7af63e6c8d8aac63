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

from polnav.filter.backend import NominalState
from polnav.filter.imu_noise import ImuNoise
from polnav.filter.quaternion import exp_s, mul_s, normalize_s

__all__ = ["ErrorStateEKF"]


class ErrorStateEKF(NominalState):
    """The EKF backend of :class:`polnav.filter.AttitudeFilter` (use that class).

    ``update(model)`` fuses one measurement model (:mod:`polnav.filter.models`) and returns
    ``(nis, y, S)`` with the state already updated; :meth:`restore` undoes it (gating)."""

    kind = "ekf"

    def __init__(self, noise: ImuNoise) -> None:
        super().__init__()
        self.noise = noise
        self.kf = ExtendedKalmanFilter(dim_x=6, dim_z=2)
        self.kf.x = np.zeros(6)
        self._F = np.eye(6)
        self._Q = np.zeros((6, 6))
        self._H = {d: np.zeros((d, 6)) for d in (1, 2, 3)}

    # -- propagation ------------------------------------------------------------------------
    def predict(self, omega, dt: float) -> None:
        """Propagate by ``dt`` seconds at the measured body rate ``omega`` (rad/s), held constant."""
        b = self.b
        wx = (float(omega[0]) - b[0]) * dt
        wy = (float(omega[1]) - b[1]) * dt
        wz = (float(omega[2]) - b[2]) * dt
        dq = exp_s(wx, wy, wz)
        self.q = normalize_s(mul_s(self.q, dq))
        # Exp(-w dt) as a matrix = R(dq).T
        w, x, y, z = dq
        F = self._F
        F[0, 0] = 1 - 2 * (y * y + z * z)
        F[0, 1] = 2 * (x * y + w * z)
        F[0, 2] = 2 * (x * z - w * y)
        F[1, 0] = 2 * (x * y - w * z)
        F[1, 1] = 1 - 2 * (x * x + z * z)
        F[1, 2] = 2 * (y * z + w * x)
        F[2, 0] = 2 * (x * z + w * y)
        F[2, 1] = 2 * (y * z - w * x)
        F[2, 2] = 1 - 2 * (x * x + y * y)
        F[0, 3] = F[1, 4] = F[2, 5] = -dt
        kf = self.kf
        kf.F = F
        kf.Q = self.noise.discrete_q(dt, self._Q, math.sqrt(wx * wx + wy * wy + wz * wz) / dt)
        # filterpy: x = F x (x is zero between steps), P = F P F.T + Q
        kf.predict()

    # -- update -----------------------------------------------------------------------------
    def update(self, model):
        """Fuse ``model``; returns ``(nis, y, S)``. The state is updated and the error injected;
        call :meth:`restore` to undo (a rejected measurement)."""
        kf = self.kf
        self._save()
        h, H3 = model.predict_and_jacobian(self.q)
        H = self._H[model.dim]  # the bias columns stay zero
        H[:, :3] = H3
        kf.update(model.z, lambda _x: H, lambda _x: h, R=model.R, residual=model.residual)
        y = kf.y
        nis = float(y @ kf.SI @ y)
        self._inject()
        return nis, y, kf.S
