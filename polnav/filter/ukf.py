"""Unscented attitude filter in the USQUE style on :class:`filterpy.kalman.UnscentedKalmanFilter`.

Nominal state: ``q_nb`` (scalar-first Hamilton, body FRD to NED), the gyro bias ``b`` and, when
estimated, the gyro correction ``C`` (:mod:`polnav.filter.backend`). The filterpy state is the
error ``x = [dtheta, dbias(, dC)]`` (6 or 15) about the nominal, with the same right
(body-frame) convention as the EKF, ``q = q_hat (x) Exp(dtheta)``, ``b = b_hat + dbias``,
``C = C_hat + dC``, so filterpy's state length equals the covariance size. Sigma points come
from ``MerweScaledSigmaPoints(n, alpha, beta, kappa)``; they are errors about the nominal (the
chart is the rotation vector), which keeps the weighted mean (Merwe's first weight is negative)
a linear average in the tangent space, where it is well defined:

- ``fx`` (process, all sigma points at once): sigma point ``(dtheta_i, dbias_i, dC_i)`` -> the
  attitude ``Exp(dtheta_i)`` relative to ``q_hat`` propagated with its own bias and correction,
  expressed relative to the propagated nominal ``q_hat (x) Exp(w dt)`` (``w = (I + C_hat) u``,
  ``u = omega - b_hat``): with ``w_i = (I + C_hat + dC_i) (u - dbias_i)``,
  ``dtheta_i' = Log(Exp(-w dt) (x) Exp(dtheta_i) (x) Exp(w_i dt))``;
- ``x_mean_fn`` / ``residual_x`` / ``state_add``: the weighted mean, difference and sum in the
  chart (rotation-vector part wrapped to norm <= pi);
- ``hx``: for Euler models, the model of :mod:`polnav.filter.models` at
  ``q_hat (x) Exp(dtheta_i)``; for vector models (sun, gravity, magnetometer), anchored at the
  measured direction ``m``: the measured value is the geodesic rotation from ``m`` to the
  predicted ``R(q_hat).T r`` and sigma point ``i`` predicts the geodesic rotation from ``m`` to
  ``Exp(dtheta_i) m`` (see :func:`_vector_sigmas`: the model's own form, evaluated at the sigma
  points, makes the update overconfident when the attitude about the vector is poorly known);
  ``z_mean_fn`` / ``residual_z``: the model's (wrapped angles); ``hx`` maps all the sigma
  points at once (:meth:`_Ukf.update`, filterpy's update with a vectorized ``hx``);
- after each predict and update the mean error is injected into the nominal and reset to zero.

The unscented transform is filterpy's formula, passed vectorized through its ``UT`` hook.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from polnav.filter.backend import NominalState, corrected_rate_s, inv_small
from polnav.filter.compiled import kernels
from polnav.filter.imu_noise import ImuNoise
from polnav.filter.quaternion import conjugate_s, exp_s, mul_s, normalize_s

__all__ = ["UsqueUKF"]


def _wrap_rotvec(d):
    """Rotation-vector parts (the first 3 of the last axis) of norm > pi replaced by their
    equivalent of norm < pi."""
    d = np.asarray(d, dtype=np.float64)
    th = np.sqrt(np.sum(d[..., :3] * d[..., :3], axis=-1))
    if np.all(th <= math.pi):
        return d
    d = d.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(th > math.pi, 1.0 - 2.0 * math.pi / th, 1.0)
    d[..., :3] *= scale[..., None]
    return d


def residual_x(a, b):
    """``a - b`` in the error chart (works on stacks of sigma points)."""
    return _wrap_rotvec(np.subtract(a, b))


def state_add(x, dx):
    """``x + dx`` in the error chart."""
    return _wrap_rotvec(np.add(x, dx))


def x_mean_fn(sigmas, Wm):
    """Weighted mean of error sigma points: linear in the tangent space (negative weights allowed)."""
    return np.dot(Wm, sigmas)


def robust_sqrt(A):
    """``U`` with ``U.T @ U = A`` (upper Cholesky factor, as filterpy expects); if ``A`` has lost
    its positive definiteness to rounding, the symmetric part with its eigenvalues clipped at a
    tiny floor instead (never an exception in the middle of a flight)."""
    try:
        return np.linalg.cholesky(A).T  # numpy's: half the call overhead of scipy's
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(0.5 * (A + A.T))
        w = np.maximum(w, 1e-18 * max(1.0, float(np.max(np.abs(w)))))
        return np.sqrt(w)[:, None] * V.T


def _unscented_transform(sigmas, Wm, Wc, noise_cov=None, mean_fn=None, residual_fn=None):
    """filterpy's unscented transform, vectorized over the sigma points (the ``UT`` hook)."""
    x = np.dot(Wm, sigmas) if mean_fn is None else mean_fn(sigmas, Wm)
    y = sigmas - x if residual_fn is None else residual_fn(sigmas, x)
    P = (y.T * Wc) @ y
    if noise_cov is not None:
        P = P + noise_cov
    return x, P


#: the Hamilton product as a tensor: ``(p (x) q)_i = sum_jk _HAMILTON[i, j, k] p_j q_k``
_HAMILTON = np.zeros((4, 4, 4))
for _i, _j, _k, _s in ((0, 0, 0, 1), (0, 1, 1, -1), (0, 2, 2, -1), (0, 3, 3, -1),
                       (1, 0, 1, 1), (1, 1, 0, 1), (1, 2, 3, 1), (1, 3, 2, -1),
                       (2, 0, 2, 1), (2, 1, 3, -1), (2, 2, 0, 1), (2, 3, 1, 1),
                       (3, 0, 3, 1), (3, 1, 2, 1), (3, 2, 1, -1), (3, 3, 0, 1)):
    _HAMILTON[_i, _j, _k] = _s


def _exp_columns(v):
    """``Exp(v_i)`` of the rows of ``v`` (k x 3) as the columns of a 4 x k array."""
    vt = v.T
    th2 = np.einsum("ik,ik->k", vt, vt)
    th = np.sqrt(th2)
    small = th < 1e-8
    k = np.where(small, 0.5 - th2 / 48.0, np.sin(0.5 * th) / np.where(small, 1.0, th))
    out = np.empty((4, v.shape[0]))
    out[0] = np.cos(0.5 * th)
    out[1:] = k * vt
    return out


def _log_columns(q):
    """``Log`` of the unit quaternions in the columns of ``q`` (4 x k) as the rows of a k x 3
    array (norm <= pi: the canonical sign)."""
    w, xyz = q[0], q[1:]
    s = np.sqrt(np.einsum("ik,ik->k", xyz, xyz))
    small = s < 1e-8
    sgn = np.where(w < 0, -1.0, 1.0)
    th = 2.0 * np.arctan2(s, sgn * w)
    # small angles: 2 / w (w is about +-1 there); else sgn * th / s
    k = np.where(small, 2.0 / np.where(w == 0, 1.0, w), sgn * th / np.where(small, 1.0, s))
    return (k * xyz).T


def _process_rotvec(dq_conj, a, v):
    """``Log(dq_conj (x) Exp(a_i) (x) Exp(v_i))`` for the rows of ``a`` and ``v`` (k x 3): the
    process model of every sigma point in a few array operations."""
    w, x, y, z = dq_conj
    left = np.array(((w, -x, -y, -z), (x, w, -z, y), (y, z, w, -x), (z, -y, x, w)))  # dq_conj (x) .
    return _log_columns(np.einsum("ijk,jn,kn->in", _HAMILTON, left @ _exp_columns(a), _exp_columns(v)))


def _vector_sigmas(model, dth):
    """A vector measurement (:class:`~polnav.filter.models.VectorModel`) for the sigma points
    ``dth`` (k x 3), anchored at the measured direction ``m``.

    Returns per sigma point the geodesic rotation from ``m`` to ``Exp(dtheta_i) m`` in the
    tangent basis ``T = [t1, t2]`` of ``m``; the measured value is the geodesic rotation from
    ``m`` to the predicted ``h = R(q_hat).T r``, ``-model.predict(q_hat)`` exactly. The truth ``q_hat (x) Exp(dtheta)`` satisfies ``z = hs(dtheta)``
    up to the noise, the same as the model's ``0 = h(q_hat (x) Exp(dtheta))``, but the function
    of ``dtheta`` is invariant under rotations about the *measured* direction (the direction the
    measurement cannot observe, at the truth), not about the *predicted* one: evaluated at the
    sigma points, the model's form would tilt the unobservable axis by the innovation angle
    and, with a wide uncertainty about the sun axis, leak it into the observed components (an
    overconfident update). To first order both are ``T.T dtheta``, the EKF's."""
    B = np.empty((3, 3))
    B[:, :2] = model.T
    B[:, 2] = model.m
    a = dth @ B  # components along t1, t2, m
    th = np.sqrt(np.sum(a * a, axis=1))
    small = th < 1e-9
    th_s = np.where(small, 1.0, th)
    c, sn = np.cos(th), np.sin(th)
    # Exp(dtheta) m in the basis (t1, t2, m) (Rodrigues), u = dtheta / |dtheta|:
    # v = (u2 s + u1 u3 (1 - c), -u1 s + u2 u3 (1 - c), c + u3^2 (1 - c)); small angles: (a2, -a1, 1)
    f1 = np.where(small, 1.0, sn / th_s)
    f2 = np.where(small, 0.5, (1.0 - c) / (th_s * th_s))
    a1, a2, a3 = a[:, 0], a[:, 1], a[:, 2]
    v1 = a2 * f1 + a1 * a3 * f2
    v2 = -a1 * f1 + a2 * a3 * f2
    v3 = c + a3 * a3 * f2
    # m x v = (-v2, v1, 0); the geodesic rotation vector: angle(m, v) unit(m x v)
    r = np.sqrt(v1 * v1 + v2 * v2)
    k = np.where(r > 1e-12, np.arctan2(r, v3) / np.where(r > 1e-12, r, 1.0), 1.0)
    hs = np.empty((a.shape[0], 2))
    hs[:, 0] = -v2 * k
    hs[:, 1] = v1 * k
    return hs


class _Points(MerweScaledSigmaPoints):
    """filterpy's Merwe scaled sigma points and weights, the points drawn in one vectorized
    step: the rows ``x``, ``x + U[k]``, ``x - U[k]`` (``U.T U = (lambda + n) P``), as filterpy's
    loop with its default ``subtract`` gives them."""

    def sigma_points(self, x, P):
        x = np.asarray(x, dtype=np.float64)
        n = self.n
        U = self.sqrt((self.alpha**2 * (n + self.kappa)) * np.asarray(P, dtype=np.float64))  # lambda + n
        return np.concatenate((x[None, :], x + U, x - U))


class _Ukf(UnscentedKalmanFilter):
    """filterpy's UKF with the cross covariance computed in one vectorized step, and a predict
    that leaves out filterpy's closing redraw of the sigma points from the prior: the backend
    injects the predicted error into the nominal state right after, and :meth:`UsqueUKF.update`
    draws its points around the zero error then, so the redrawn ones would never be used (the
    redraw is a Cholesky factorization, a sixth of the predict's time); and the process model
    run over all the points at once."""

    def compute_process_sigmas(self, dt, fx=None, **fx_args) -> None:
        """filterpy's, with ``fx`` given the whole (points x n) array of sigma points and
        returning the propagated array (vectorized, not one call per point)."""
        fx = self.fx if fx is None else fx
        self.sigmas_f = fx(self.points_fn.sigma_points(self.x, self.P), dt, **fx_args)

    def predict(self, dt=None, UT=None, fx=None, **fx_args) -> None:
        self.compute_process_sigmas(self._dt if dt is None else dt, fx, **fx_args)
        self.x, self.P = (UT or _unscented_transform)(self.sigmas_f, self.Wm, self.Wc, self.Q,
                                                      self.x_mean, self.residual_x)
        self.x_prior = np.copy(self.x)
        self.P_prior = np.copy(self.P)

    def update(self, z, R=None, UT=None, hx=None, **hx_args) -> None:
        """filterpy's update (the same formulas in the same order), with ``hx`` given the whole
        (points x n) array of sigma points and returning the (points x dim_z) predictions, as
        ``fx`` is in :meth:`compute_process_sigmas`: filterpy calls ``hx`` once per point, and
        the vector models are computed for all the points in one numpy pass. ``R`` is required."""
        self.sigmas_h = np.atleast_2d((hx or self.hx)(self.sigmas_f, **hx_args))
        zp, self.S = (UT or _unscented_transform)(self.sigmas_h, self.Wm, self.Wc, R, self.z_mean, self.residual_z)
        self.SI = self.inv(self.S)
        Pxz = self.cross_variance(self.x, zp, self.sigmas_f, self.sigmas_h)
        self.K = np.dot(Pxz, self.SI)
        self.y = self.residual_z(z, zp)
        self.x = self.state_add(self.x, np.dot(self.K, self.y))
        self.P = self.P - np.dot(self.K, np.dot(self.S, self.K.T))
        self.z = np.array(z, copy=True)
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()
        self._log_likelihood = self._likelihood = self._mahalanobis = None

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        dx = self.residual_x(sigmas_f, x)
        dz = self.residual_z(sigmas_h, z)
        return (dx.T * self.Wc) @ dz


class UsqueUKF(NominalState):
    """The UKF backend of :class:`polnav.filter.AttitudeFilter` (use that class)."""

    kind = "ukf"

    def __init__(self, noise: ImuNoise, alpha: float = 0.5, beta: float = 2.0, kappa: float = 0.0,
                 n: int = 6) -> None:
        super().__init__(n)
        self.noise = noise
        self.points = _Points(n, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=robust_sqrt)
        self.kf = _Ukf(
            dim_x=n,
            dim_z=2,
            dt=0.01,
            hx=None,
            fx=self._fx,
            points=self.points,
            x_mean_fn=x_mean_fn,
            residual_x=residual_x,
            state_add=state_add,
            sqrt_fn=robust_sqrt,
        )
        self.kf.inv = inv_small  # the closed-form inverse of the small innovation covariance
        self._Q = np.zeros((n, n))
        self._u = np.zeros(3)
        self._dq_conj = (1.0, 0.0, 0.0, 0.0)
        self._noise = self.noise_terms()
        self._lam_n = alpha**2 * (n + kappa)  # lambda + n: the sigma points' scale of P

    # -- propagation ------------------------------------------------------------------------
    def _fx(self, sig, dt):
        """The process model over all sigma points ``sig`` (points x n), see the module docstring."""
        u = self._u - sig[:, 3:6]
        if self.n == 15:
            C = np.asarray(self.c).reshape(3, 3) + sig[:, 6:].reshape(-1, 3, 3)
            u = u + np.einsum("kij,kj->ki", C, u)
        out = sig.copy()
        out[:, :3] = _process_rotvec(self._dq_conj, sig[:, :3], u * dt)
        return out

    def predict(self, omega, dt: float):
        """Propagate by ``dt`` at the measured rate ``omega``; returns the step's body rotation
        ``Exp(w dt)`` (a quaternion tuple)."""
        b = self.b
        self._u = np.array((float(omega[0]) - b[0], float(omega[1]) - b[1], float(omega[2]) - b[2]))
        self.w = w = corrected_rate_s(omega, b, self.c)
        dq = exp_s(w[0] * dt, w[1] * dt, w[2] * dt)
        self._dq_conj = conjugate_s(dq)
        kf = self.kf
        rate = 0.0 if self.n == 15 else math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        kf.Q = self.noise.discrete_q(dt, self._Q, rate)
        kf.predict(dt=dt, UT=_unscented_transform)
        self.q = normalize_s(mul_s(self.q, dq))
        self._inject()
        return dq

    def run(self, x: np.ndarray, P: np.ndarray, t0: float, ts: np.ndarray, ws: np.ndarray, rows: tuple,
            gravity: tuple) -> tuple[int, int, int]:
        """:func:`polnav.filter.propagation.ukf_run` (see :meth:`NominalState.predict_block`): it
        stops before a sample whose covariance it cannot factor (:func:`robust_sqrt` takes it)."""
        pts = self.points
        return kernels().ukf_run(x, P, t0, ts, ws, self._noise, *rows, *gravity, pts.Wm, pts.Wc, self._lam_n)

    # -- update -----------------------------------------------------------------------------
    def update(self, model, R=None):
        """Fuse ``model`` (with the covariance ``R``, default ``model.R``); returns
        ``(nis, y, S)`` with the error injected (see :meth:`restore`)."""
        kf = self.kf
        self._save()
        q = self.q
        kf.sigmas_f = self.points.sigma_points(self.zero, kf.P)
        kf.residual_z = model.residual
        kf.z_mean = model.mean
        if model.kind == "vector":
            # anchored at the measured direction: z is the geodesic from m to the prediction
            z = -np.asarray(model.predict(q), dtype=np.float64)

            def hx(sig):
                return _vector_sigmas(model, sig[:, :3])
        else:
            z = model.z
            predict = model.predict

            def hx(sig):
                return np.array([predict(mul_s(q, exp_s(a[0], a[1], a[2]))) for a in sig.tolist()])

        kf.update(z, R=model.R if R is None else R, UT=_unscented_transform, hx=hx)
        y = kf.y
        nis = float(y @ kf.SI @ y)
        kf.P = 0.5 * (kf.P + kf.P.T)
        self._inject()
        return nis, y, kf.S
