"""What the two filter backends share: the nominal state around which filterpy holds the error.

The nominal attitude ``q`` (scalar-first tuple, body FRD to NED), gyro bias ``b`` (rad/s) and,
with the sensitivity estimated, the gyro correction ``c`` (the 3x3 matrix ``C`` row-major, a
9-tuple): the bias-corrected body rate is ``w = (I + C) (omega_measured - b)``. filterpy's ``kf.x``
is the error ``[dtheta, dbias(, dC)]`` (zero between steps) and ``kf.P`` its covariance, 6x6 or
15x15, with the right (body-frame) error ``q = q_hat (x) Exp(dtheta)``, ``b = b_hat + dbias``,
``C = C_hat + dC``.
"""

from __future__ import annotations

import numpy as np

from polnav.filter.gating import gate
from polnav.filter.quaternion import exp_s, mul_s, normalize_s

__all__ = ["NominalState", "corrected_rate_s", "inv_small", "rows_for", "sensitivity_of"]

#: the gyro correction of an ideal gyro (``C = 0``)
C_ZERO = (0.0,) * 9

#: filterpy's error state between steps, per length (read-only and shared: filterpy replaces
#: ``x`` at every predict and update, never writes it in place)
_ZERO_ERRORS = {n: np.zeros(n) for n in (6, 15)}
for _z in _ZERO_ERRORS.values():
    _z.flags.writeable = False


_NO_ROWS = {n: (np.empty((0, 19)), np.empty((0, n, n))) for n in (6, 15)}


def rows_for(k: int, first: int, every: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty history rows for the compiled propagation (:mod:`polnav.filter.propagation`) to
    record the states after the samples ``first, first + every, ...`` of ``k`` into: ``x``
    (m, 19) ``[q, b, c, roll, pitch, yaw]`` and ``P`` (m, n, n)."""
    if every <= 0 or first >= k:
        return _NO_ROWS[n]
    m = (k - 1 - first) // every + 1
    return np.empty((m, 19)), np.empty((m, n, n))


def corrected_rate_s(omega, b, c) -> tuple[float, float, float]:
    """``(I + C) (omega - b)`` on floats: the body rate from a gyro sample (rad/s)."""
    ux, uy, uz = float(omega[0]) - b[0], float(omega[1]) - b[1], float(omega[2]) - b[2]
    if c is C_ZERO:
        return ux, uy, uz
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = c
    return (ux + c0 * ux + c1 * uy + c2 * uz,
            uy + c3 * ux + c4 * uy + c5 * uz,
            uz + c6 * ux + c7 * uy + c8 * uz)


def sensitivity_of(c) -> np.ndarray:
    """The gyro sensitivity error ``S = (I + C)^-1 - I`` (``omega_measured = (I + S) omega +
    bias``) of a correction ``C``: a row-major 9-sequence gives a 3x3, an (n, 9) array (n, 3, 3)."""
    c = np.asarray(c, dtype=np.float64)
    eye = np.eye(3)
    return np.linalg.inv(eye + c.reshape(c.shape[:-1] + (3, 3))) - eye


def inv_small(S: np.ndarray) -> np.ndarray:
    """``S^-1`` for filterpy's ``inv`` hook (``KalmanFilter``, ``UnscentedKalmanFilter``): the
    closed form for a 1x1 or 2x2 ``S`` (symmetric positive definite: ``H P H.T + R``), numpy's
    otherwise (and for a non-positive one, which numpy inverts or rejects)."""
    if S.shape == (2, 2):
        (a, b), (c, d) = S.tolist()
        det = a * d - b * c
        if det > 0.0:
            return np.array(((d / det, -b / det), (-c / det, a / det)))
    elif S.shape == (1, 1) and S[0, 0] > 0.0:
        return 1.0 / S
    return np.linalg.inv(S)


class NominalState:
    """Nominal ``q``, ``b``, ``c`` and filterpy's ``kf`` (set by the subclass): state snapshots
    for delayed fusion, undo of a gated update, the error injection after an update, and the
    compiled propagation's state (the subclass's ``run`` calls its kernel).
    ``n``: the error state's length, 6 (attitude and bias) or 15 (and the gyro correction)."""

    kf: object

    def __init__(self, n: int = 6) -> None:
        if n not in _ZERO_ERRORS:
            raise ValueError(f"the error state has 6 or 15 components, not {n}")
        self.n = n
        self.zero = _ZERO_ERRORS[n]
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.b = np.zeros(3)
        self.c = C_ZERO
        #: the corrected body rate (rad/s) of the latest propagation step
        self.w = (0.0, 0.0, 0.0)
        self._saved = None

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def noise_terms(self) -> np.ndarray:
        """``[gyro_noise^2, gyro_bias_walk^2, gyro_scale_sigma, Q_CC per second]``: the process
        noise as the compiled propagation (:mod:`polnav.filter.propagation`) takes it."""
        nz = self.noise
        return np.array((nz.gyro_noise * nz.gyro_noise, nz.gyro_bias_walk * nz.gyro_bias_walk, nz.gyro_scale_sigma,
                         nz.sensitivity_walk_q))

    def vector(self, rot) -> np.ndarray:
        """``[q, b, c, rot, w]`` (23,), the state as the compiled propagation takes it, with the
        quaternion ``rot`` to multiply the steps into (:mod:`polnav.filter.propagation`)."""
        return np.array((*self.q, *self.b.tolist(), *self.c, *rot, *self.w))

    def set_vector(self, x: np.ndarray, P: np.ndarray) -> tuple:
        """The state after a compiled propagation (``x`` as :meth:`vector` gives it, ``P``);
        returns its ``rot``."""
        v = self.set_nominal(x, P)
        self.w = tuple(v[20:])
        return tuple(v[16:20])

    def set_nominal(self, x: np.ndarray, P: np.ndarray) -> list[float]:
        """``q, b, c`` from ``x[:16]`` (:meth:`vector`'s layout) and the covariance ``P``;
        returns ``x`` as a list."""
        v = x.tolist()
        self.q = tuple(v[:4])
        self.b = x[4:7]
        if self.n == 15:
            self.c = tuple(v[7:16])
        self.kf.P = P
        return v

    def predict_block(self, t0: float, ts: np.ndarray, ws: np.ndarray, rot: tuple, first: int, every: int,
                      gravity: tuple) -> tuple[int, int, tuple, np.ndarray, np.ndarray]:
        """:meth:`predict` from ``t0`` over the samples ``ws`` (k, 3) at the times ``ts`` (k,),
        compiled (:mod:`polnav.filter.propagation`, whose docstring has the arguments): ``rot``
        multiplied by every step's rotation, the rows after the samples ``first, first + every,
        ...`` (none with ``every = 0``), ``gravity = (g, acc_at, acc, gpar, gout)`` the inertial
        average's samples. Returns the samples propagated and accelerometer samples taken (the
        kernel may stop early), ``rot`` and the rows recorded."""
        x, P = self.vector(rot), self.kf.P.copy()
        rows_x, rows_P = rows_for(ts.size, first, every, self.n)
        done, r, e = self.run(x, P, t0, ts, ws, (first, every, rows_x, rows_P), gravity)
        return done, e, self.set_vector(x, P), rows_x[:r], rows_P[:r]

    def fuse(self, model, s2: float, threshold: float) -> tuple[float, float, bool, list, list]:
        """Fuse ``model`` (:mod:`polnav.filter.models`) with its covariance ``R + s2 (H w)(H w).T``
        (``s2 > 0``: a timestamp's variance, :meth:`~polnav.filter.models.VectorModel.turning_cov`)
        and gate it (:func:`~polnav.filter.gating.gate` against ``threshold``); a rejected update
        leaves the state. Returns ``(nis, test ratio, accepted, y, diagonal of S)`` (lists)."""
        nis, y, S = self.update(model, model.turning_cov(self.q, self.w, s2) if s2 > 0 else None)
        ratio, accepted = gate(nis, threshold)
        if not accepted:
            self.restore()
        return nis, ratio, accepted, np.ravel(y).tolist(), np.diagonal(np.atleast_2d(S)).tolist()

    def reset(self, q, b, P, c=None) -> None:
        self.q = normalize_s(tuple(float(v) for v in q))
        self.b = np.array(b, dtype=np.float64)
        self.c = C_ZERO if c is None or self.n == 6 else tuple(float(v) for v in c)
        self.kf.P = np.array(P, dtype=np.float64)
        self.kf.x = self.zero

    # ``b`` and ``kf.P`` are never written in place (filterpy and the backends replace them with
    # new arrays at every predict / update / reset), so a snapshot shares them without copying.
    def get_state(self):
        return (self.q, self.b, self.c, self.kf.P, self.w)

    def set_state(self, s) -> None:
        self.q, self.b, self.c, self.kf.P, self.w = s
        self.kf.x = self.zero

    def _save(self) -> None:
        """Remember the state before an update (:meth:`restore` undoes it)."""
        self._saved = (self.q, self.b, self.c, self.kf.P)

    def restore(self) -> None:
        """Undo the last update."""
        self.q, self.b, self.c, P = self._saved
        self.kf.P = P
        self.kf.x = self.zero

    def _inject(self) -> None:
        """Move the error ``kf.x`` into the nominal state and reset it to zero."""
        x = self.kf.x.tolist()
        x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
        if x0 != 0.0 or x1 != 0.0 or x2 != 0.0:
            self.q = normalize_s(mul_s(self.q, exp_s(x0, x1, x2)))
        b0, b1, b2 = self.b.tolist()
        self.b = np.array((b0 + x3, b1 + x4, b2 + x5))
        if self.n == 15:
            c0, c1, c2, c3, c4, c5, c6, c7, c8 = self.c
            self.c = (c0 + x[6], c1 + x[7], c2 + x[8], c3 + x[9], c4 + x[10], c5 + x[11], c6 + x[12], c7 + x[13],
                      c8 + x[14])
        self.kf.x = self.zero
