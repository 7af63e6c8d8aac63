"""The propagation of a run of gyro samples in one compiled call (numba): the EKF's and the
UKF's predict (:mod:`polnav.filter.ekf`, :mod:`polnav.filter.ukf`, whose docstrings give the
equations), sample after sample with the same arithmetic, the covariance by the same formulas
in another summation order (docs/filter.md: the two paths agree to rounding), with the inertial
gravity average's samples (:func:`polnav.filter.gravity.average_step`) in between.

Both kernels propagate the state ``x = [q (4), b (3), c (9), rot (4), w (3)]`` (written in
place: the nominal state, a quaternion ``rot`` that every step's rotation ``Exp(w dt)`` is
multiplied into, the corrected rate ``w`` of the last step) and its covariance ``P`` (in place
too) from ``t0`` through the samples ``ts`` (k,) after ``t0`` and ``ws`` (k, 3), with the noise
``[gyro_noise^2, gyro_bias_walk^2, gyro_scale_sigma, Q_CC per second]``. They record the states
after the samples ``first, first + every, ...`` into ``rows_x`` (m, 19) ``[q, b, c, roll, pitch,
yaw]`` (rad, :func:`~polnav.filter.quaternion.euler_zyx_s`) and ``rows_P`` (m, n, n)
(:func:`polnav.filter.backend.rows_for`). After the
samples ``acc_at`` (increasing indices) the accelerometer samples ``acc`` join the average ``g``
(:func:`_gravity_samples`; ``rot`` is the rotation since its last sample). They return the
number of samples propagated, of rows recorded and of accelerometer samples taken: all of them
but for a stop after a sample that makes the average due for a fusion, and, in the UKF, before a
sample whose covariance it cannot factor.

Compiled on first use and cached by numba beside this file. numba's cache sees changes to this
file only, not to the functions compiled from others (:data:`COMPILED_FROM`, not cached on their
own: compiled into the kernels that call them): :data:`DEPENDENCIES` is the digest of their
source (a test checks it), so that a change there changes this file and renews the cache.
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba import njit

from polnav.filter.gating import gate
from polnav.filter.gravity import average_step, average_variance, next_fusion
from polnav.filter.imu_noise import q_diagonals
from polnav.filter.models import euler_rows_s, geodesic_s, tangent_cov_s, tangent_s, unit3_s
from polnav.filter.quaternion import (
    conjugate_s,
    euler_zyx_s,
    exp_s,
    inverse_matrix_s,
    log_s,
    matvec_s,
    mul_s,
    normalize_s,
    rotate_inverse_s,
)

__all__ = ["COMPILED_FROM", "DEPENDENCIES", "check_run", "ekf_run", "ekf_update", "gravity_blocks", "ukf_run", "warm_up"]

#: sha256 of the source of the functions below compiled from other modules, in their order
DEPENDENCIES = "8d1abed976a8ee5f787da48412ac23825d92efd81fb690565d0a7c6e1b6da7fc"

_exp = njit(exp_s)
_log = njit(log_s)
_mul = njit(mul_s)
_normalize = njit(normalize_s)
_conjugate = njit(conjugate_s)
_inverse_matrix = njit(inverse_matrix_s)
_q_diagonals = njit(q_diagonals)
_euler = njit(euler_zyx_s)
_matvec = njit(matvec_s)
_rotate_inverse = njit(rotate_inverse_s)
_gate = njit(gate)


def _with(fn, **helpers):
    """``fn`` with the module functions it calls replaced by ``helpers``, their compiled forms."""
    return types.FunctionType(fn.__code__, {**fn.__globals__, **helpers}, fn.__name__, fn.__defaults__, fn.__closure__)


_average_step = njit(_with(average_step, normalize_s=_normalize, inverse_matrix_s=_inverse_matrix, matvec_s=_matvec,
                           log_s=_log))
_geodesic = njit(_with(geodesic_s, rotate_inverse_s=_rotate_inverse))
_euler_rows = njit(_with(euler_rows_s, euler_zyx_s=_euler))
_tangent = njit(tangent_s)
_tangent_cov = njit(tangent_cov_s)
_unit3 = njit(unit3_s)
_next_fusion = njit(next_fusion)
_average_variance = njit(_with(average_variance, tangent_s=_tangent))
#: what the kernels compile from other modules (:data:`DEPENDENCIES`)
COMPILED_FROM = (exp_s, log_s, mul_s, normalize_s, conjugate_s, inverse_matrix_s, matvec_s, q_diagonals, euler_zyx_s,
                 average_step, rotate_inverse_s, gate, geodesic_s, euler_rows_s, tangent_s, tangent_cov_s, unit3_s,
                 next_fusion, average_variance)


@njit(cache=True)
def check_run(ts, ws, max_rate, at, acc):
    """0 for finite times ``ts`` (k,), strictly increasing, rates ``ws`` (k, 3) within
    ``max_rate`` per axis and accelerometer samples ``acc`` (m, 3) finite after the samples
    ``at`` (m,), increasing indices; 1 for such times that do not increase; -1 for a rate beyond
    (or not a number), -2 for a time not finite, -3 for bad indices, -4 for a sample not finite."""
    out = 0
    for s in range(ts.shape[0]):
        for j in range(3):
            if not abs(ws[s, j]) < max_rate:
                return -1
        if not math.isfinite(ts[s]):
            return -2
        if s > 0 and not ts[s] > ts[s - 1]:
            out = 1
    for e in range(at.shape[0]):
        if at[e] < 0 or at[e] >= ts.shape[0] or (e > 0 and at[e] <= at[e - 1]):
            return -3
        for j in range(3):
            if not math.isfinite(acc[e, j]):
                return -4
    return out


@njit(cache=True)
def _record(rows_x, rows_P, r, q, b, c, P):
    row = rows_x[r]
    for i in range(4):
        row[i] = q[i]
    for i in range(3):
        row[4 + i] = b[i]
    for i in range(9):
        row[7 + i] = c[i]
    row[16], row[17], row[18] = _euler(q)
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            rows_P[r, i, j] = P[i, j]


@njit(cache=True)
def _gravity_samples(g, rot, t, s, acc_at, acc, e, gpar, gout):
    """The inertial gravity average's samples ``acc[e:]`` that come after the sample ``s`` (at
    ``t``; ``acc_at`` their sample indices) into the average ``g`` (a ``GravityAverage``'s
    fields, flat), ``rot`` the body rotation since its last sample; ``gpar = [tau, v_turn]``.
    A zero sample is skipped; ``gout[:2]`` counts ``[samples added, skipped]``. Returns ``(rot,
    e, due)``, stopping after a sample that makes the average due for a fusion."""
    while e < acc_at.shape[0] and acc_at[e] == s:
        ax, ay, az = acc[e, 0], acc[e, 1], acc[e, 2]
        e += 1
        if ax * ax + ay * ay + az * az == 0.0:
            gout[1] += 1
            continue
        state = (g[0], (g[1], g[2], g[3]), g[4], g[5], g[6], (g[7], g[8], g[9]), (g[10], g[11], g[12]), g[13], g[14],
                 g[15])
        W, m, s2, t_last, t_next, wb, fast, v2, ve, vc = _average_step(state, rot, (ax, ay, az), t, gpar[1], 0.0,
                                                                       gpar[0])
        g[0], g[1], g[2], g[3], g[4], g[5], g[6] = W, m[0], m[1], m[2], s2, t_last, t_next
        g[7], g[8], g[9], g[10], g[11], g[12], g[13], g[14], g[15] = wb[0], wb[1], wb[2], fast[0], fast[1], fast[2], v2, ve, vc
        rot = (1.0, 0.0, 0.0, 0.0)
        gout[0] += 1
        if t >= t_next - 1e-9:
            return rot, e, True
    return rot, e, False


@njit(cache=True)
def _add_q(P, qtt, qtb, qbb, qcc):
    for i in range(3):
        P[i, i] += qtt
        P[i, i + 3] += qtb
        P[i + 3, i] += qtb
        P[i + 3, i + 3] += qbb
    for i in range(6, P.shape[0]):
        P[i, i] += qcc


@njit(cache=True)
def _transition(P, M, A, B):
    """``P <- Phi P Phi.T`` in place for ``Phi = [[M], [0, I]]`` (``A``, ``B``: work arrays; the
    sums over ``k`` in order, with the independent sums innermost, where they vectorize)."""
    n = P.shape[0]
    A.fill(0.0)
    B.fill(0.0)
    for i in range(3):
        for k in range(n):
            m = M[i, k]
            for j in range(n):
                A[i, j] += m * P[k, j]
    for k in range(n):
        for i in range(3):
            a = A[i, k]
            for j in range(3):
                B[i, j] += a * M[j, k]
    for i in range(3):
        for j in range(3, n):
            P[i, j] = A[i, j]
            P[j, i] = A[i, j]
        for j in range(3):
            P[i, j] = B[i, j]


@njit(cache=True)
def ekf_run(x, P, t0, ts, ws, noise, first, every, rows_x, rows_P, g, acc_at, acc, gpar, gout, fus):
    """The EKF's propagation (module docstring): ``P <- Phi P Phi.T + Q`` with ``Phi = [[M],
    [0, I]]``, ``M`` its attitude rows, as ``P[:3, :3] = M P M.T``, ``P[:3, 3:] = (M P)[:, 3:]``;
    with ``gpar[4] > 0`` the average's fusions when due (:func:`_fuse_gravity`, into the rows
    ``fus``, counted in ``gout[3]``) but for an average with compensated samples, where it stops."""
    n = P.shape[0]
    k = ts.shape[0]
    g2, b2, scale, qcc_rate = noise[0], noise[1], noise[2], noise[3]
    q = (x[0], x[1], x[2], x[3])
    b = (x[4], x[5], x[6])
    bx, by, bz = b
    c = (x[7], x[8], x[9], x[10], x[11], x[12], x[13], x[14], x[15])
    rot = (x[16], x[17], x[18], x[19])
    xs = np.empty(16)
    M = np.zeros((3, n))
    A = np.empty((3, n))
    B = np.empty((3, 3))
    t_prev = t0
    wx = wy = wz = 0.0
    r = e = 0
    done = k
    for s in range(k):
        dt = ts[s] - t_prev
        t_prev = ts[s]
        ux, uy, uz = (ws[s, 0] - bx) * dt, (ws[s, 1] - by) * dt, (ws[s, 2] - bz) * dt  # u dt
        if n == 6:
            vx, vy, vz = ux, uy, uz
            M[0, 3] = M[1, 4] = M[2, 5] = -dt
            sw = scale * (math.sqrt(ux * ux + uy * uy + uz * uz) / dt)
            qcc = 0.0
        else:  # w dt = (I + C) u dt; the rate error dC u - (I + C) dbias
            vx = ux + c[0] * ux + c[1] * uy + c[2] * uz
            vy = uy + c[3] * ux + c[4] * uy + c[5] * uz
            vz = uz + c[6] * ux + c[7] * uy + c[8] * uz
            m = -dt
            for i in range(3):
                for j in range(3):
                    M[i, 3 + j] = m * (1.0 + c[3 * i + j]) if i == j else m * c[3 * i + j]
                M[i, 6 + 3 * i] = ux
                M[i, 7 + 3 * i] = uy
                M[i, 8 + 3 * i] = uz
            sw = 0.0
            qcc = qcc_rate * dt
        wx, wy, wz = vx / dt, vy / dt, vz / dt
        dq = _exp(vx, vy, vz)
        M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2] = _inverse_matrix(dq)
        q = _normalize(_mul(q, dq))
        rot = _mul(rot, dq)
        _transition(P, M, A, B)
        qtt, qtb, qbb = _q_diagonals(g2, b2, sw, dt)
        _add_q(P, qtt, qtb, qbb, qcc)
        if r < rows_x.shape[0] and s == first + r * every:
            _record(rows_x, rows_P, r, q, b, c, P)
            r += 1
        if e < acc_at.shape[0] and acc_at[e] == s:
            rot, e, due = _gravity_samples(g, rot, ts[s], s, acc_at, acc, e, gpar, gout)
            if due and gpar[4] > 0.0 and not g[15] > 0.0:
                xs[0], xs[1], xs[2], xs[3] = q
                xs[4], xs[5], xs[6] = b
                for i in range(9):
                    xs[7 + i] = c[i]
                _fuse_gravity(xs, P, g, ts[s], gpar, fus[gout[3]])
                gout[3] += 1
                q = (xs[0], xs[1], xs[2], xs[3])
                b = (xs[4], xs[5], xs[6])
                bx, by, bz = b
                c = (xs[7], xs[8], xs[9], xs[10], xs[11], xs[12], xs[13], xs[14], xs[15])
            elif due:
                gout[2] = 1
                done = s + 1
                break
    x[0], x[1], x[2], x[3] = q
    x[4], x[5], x[6] = b
    for i in range(9):
        x[7 + i] = c[i]
    x[16], x[17], x[18], x[19] = rot
    x[20], x[21], x[22] = wx, wy, wz
    return done, r, e


@njit(cache=True)
def _cholesky(a, P, L):
    """The lower Cholesky factor of ``A = a P`` (its lower triangle) into ``L``; False when ``A``
    is not positive definite."""
    n = P.shape[0]
    for j in range(n):
        d = a * P[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            v = a * P[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def ukf_run(x, P, t0, ts, ws, noise, first, every, rows_x, rows_P, g, acc_at, acc, gpar, gout, fus, Wm, Wc, lam_n):
    """The UKF's propagation (module docstring): Merwe's points ``0, +-col_j(L)`` of ``L L.T =
    lam_n P`` (``lam_n = alpha^2 (n + kappa)``), the process model of each point, the unscented
    transform with weights ``Wm``, ``Wc`` and the rotation part of the residuals wrapped, then the
    mean injected into the nominal state; it stops when the average is due (``fus`` unused)."""
    n = P.shape[0]
    npts = 2 * n + 1
    k = ts.shape[0]
    g2, b2, scale, qcc_rate = noise[0], noise[1], noise[2], noise[3]
    q = (x[0], x[1], x[2], x[3])
    b = x[4:7]  # (views: b and c change in place)
    c = x[7:16]
    rot = (x[16], x[17], x[18], x[19])
    L = np.empty((n, n))
    sig = np.empty((npts, n))
    mean = np.empty(n)
    t_prev = t0
    r = e = 0
    done = k
    for s in range(k):
        if not _cholesky(lam_n, P, L):
            done = s
            break
        dt = ts[s] - t_prev
        t_prev = ts[s]
        ux, uy, uz = ws[s, 0] - b[0], ws[s, 1] - b[1], ws[s, 2] - b[2]
        if n == 6:
            wx, wy, wz = ux, uy, uz
            sw = scale * math.sqrt(wx * wx + wy * wy + wz * wz)
            qcc = 0.0
        else:
            wx = ux + c[0] * ux + c[1] * uy + c[2] * uz
            wy = uy + c[3] * ux + c[4] * uy + c[5] * uz
            wz = uz + c[6] * ux + c[7] * uy + c[8] * uz
            sw = 0.0
            qcc = qcc_rate * dt
        x[20], x[21], x[22] = wx, wy, wz
        dq = _exp(wx * dt, wy * dt, wz * dt)
        dq_conj = _conjugate(dq)
        for i in range(npts):
            for j in range(n):
                if i == 0:
                    sig[i, j] = 0.0
                elif i <= n:
                    sig[i, j] = L[j, i - 1]
                else:
                    sig[i, j] = -L[j, i - n - 1]
        for i in range(npts):
            vx, vy, vz = ux - sig[i, 3], uy - sig[i, 4], uz - sig[i, 5]
            if n == 15:  # (I + C + dC_i) (u - dbias_i)
                cx, cy, cz = vx, vy, vz
                vx = cx + (c[0] + sig[i, 6]) * cx + (c[1] + sig[i, 7]) * cy + (c[2] + sig[i, 8]) * cz
                vy = cy + (c[3] + sig[i, 9]) * cx + (c[4] + sig[i, 10]) * cy + (c[5] + sig[i, 11]) * cz
                vz = cz + (c[6] + sig[i, 12]) * cx + (c[7] + sig[i, 13]) * cy + (c[8] + sig[i, 14]) * cz
            sig[i, 0], sig[i, 1], sig[i, 2] = _log(_mul(_mul(dq_conj, _exp(sig[i, 0], sig[i, 1], sig[i, 2])),
                                                        _exp(vx * dt, vy * dt, vz * dt)))
        mean.fill(0.0)
        for i in range(npts):
            for j in range(n):
                mean[j] += Wm[i] * sig[i, j]
        for i in range(npts):
            for j in range(n):
                sig[i, j] -= mean[j]
            th = math.sqrt(sig[i, 0] ** 2 + sig[i, 1] ** 2 + sig[i, 2] ** 2)
            if th > math.pi:
                f = 1.0 - 2.0 * math.pi / th
                sig[i, 0] *= f
                sig[i, 1] *= f
                sig[i, 2] *= f
        P.fill(0.0)
        for i in range(npts):
            for a in range(n):
                wa = Wc[i] * sig[i, a]
                for j in range(a + 1):
                    P[a, j] += wa * sig[i, j]
        for a in range(n):
            for j in range(a):
                P[j, a] = P[a, j]
        qtt, qtb, qbb = _q_diagonals(g2, b2, sw, dt)
        _add_q(P, qtt, qtb, qbb, qcc)
        q = _normalize(_mul(q, dq))
        rot = _mul(rot, dq)
        if mean[0] != 0.0 or mean[1] != 0.0 or mean[2] != 0.0:
            q = _normalize(_mul(q, _exp(mean[0], mean[1], mean[2])))
        for j in range(3):
            b[j] += mean[3 + j]
        if n == 15:
            for j in range(9):
                c[j] += mean[6 + j]
        if r < rows_x.shape[0] and s == first + r * every:
            _record(rows_x, rows_P, r, q, b, c, P)
            r += 1
        if e < acc_at.shape[0] and acc_at[e] == s:
            rot, e, due = _gravity_samples(g, rot, ts[s], s, acc_at, acc, e, gpar, gout)
            if due:
                gout[2] = 1
                done = s + 1
                break
    x[0], x[1], x[2], x[3] = q
    x[16], x[17], x[18], x[19] = rot
    return done, r, e


@njit(cache=True)
def ekf_update(x, P, w, s2, threshold, code, params, which, R, out):
    """The EKF's measurement update (:meth:`polnav.filter.ekf.ErrorStateEKF.update`'s filterpy
    formulas at the error ``x_err = 0``, the sums in another order) with the gate: the model
    (``code`` 0: a vector, ``params = [m, r, t1, t2]``, :func:`~polnav.filter.models.geodesic_s`;
    1: Euler angles ``which`` measured as ``params``, residuals wrapped) gives the residual ``y``
    and ``H = [H_att, 0]`` at ``q``, then ``R_t = R + s2 (H w)(H w).T``, ``S = H P H.T + R_t``,
    ``K = P H.T S^-1``, ``nis = y.T S^-1 y`` and the test ratio ``nis / threshold``. Accepted,
    the error ``K y`` is injected into ``x = [q, b, c]`` (in place; ``c`` with 15 states) and
    the Joseph form ``(I - K H) P (I - K H).T + K R_t K.T`` returned; rejected, ``x`` stays and
    ``P`` itself is returned. ``out = [nis, ratio, accepted, y (2), S's diagonal (2)]``."""
    n = P.shape[0]
    q = (x[0], x[1], x[2], x[3])
    H = np.zeros((2, 3))
    y = np.zeros(2)
    if code == 0:
        d = 2
        m = (params[0], params[1], params[2])
        h0, h1 = _geodesic(q, m, (params[3], params[4], params[5]), (params[6], params[7], params[8]),
                           (params[9], params[10], params[11]))
        y[0], y[1] = 0.0 - h0, 0.0 - h1
        for k in range(3):
            H[0, k] = params[6 + k]
            H[1, k] = params[9 + k]
    else:
        d = which.shape[0]
        e, rows = _euler_rows(q)
        for a in range(d):
            i = which[a]
            y[a] = (params[a] - e[i] + math.pi) % (2.0 * math.pi) - math.pi
            for k in range(3):
                H[a, k] = rows[i][k]
    Rt = np.empty((d, d))
    for a in range(d):
        ra = H[a, 0] * w[0] + H[a, 1] * w[1] + H[a, 2] * w[2]
        for c in range(d):
            rc = H[c, 0] * w[0] + H[c, 1] * w[1] + H[c, 2] * w[2]
            Rt[a, c] = R[a, c] + s2 * ra * rc
    PHT = np.zeros((n, d))
    for i in range(n):
        for a in range(d):
            for k in range(3):
                PHT[i, a] += P[i, k] * H[a, k]
    S = np.zeros((d, d))
    for a in range(d):
        for c in range(d):
            for k in range(3):
                S[a, c] += H[a, k] * PHT[k, c]
            S[a, c] += Rt[a, c]
    SI = np.empty((d, d))  # backend.inv_small's closed form
    if d == 1:
        SI[0, 0] = 1.0 / S[0, 0]
        nis = y[0] * SI[0, 0] * y[0]
    else:
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        SI[0, 0], SI[0, 1], SI[1, 0], SI[1, 1] = S[1, 1] / det, -S[0, 1] / det, -S[1, 0] / det, S[0, 0] / det
        nis = (y[0] * SI[0, 0] + y[1] * SI[1, 0]) * y[0] + (y[0] * SI[0, 1] + y[1] * SI[1, 1]) * y[1]
    ratio, accepted = _gate(nis, threshold)
    out[0], out[1], out[2] = nis, ratio, 1.0 if accepted else 0.0
    out[3], out[4] = y[0], (y[1] if d == 2 else math.nan)
    out[5], out[6] = S[0, 0], (S[1, 1] if d == 2 else math.nan)
    if not accepted:
        return P
    K = np.zeros((n, d))
    for i in range(n):
        for a in range(d):
            for c in range(d):
                K[i, a] += PHT[i, c] * SI[c, a]
    dx = np.zeros(n)
    KH = np.zeros((n, 3))
    for i in range(n):
        for a in range(d):
            dx[i] += K[i, a] * y[a]
            for k in range(3):
                KH[i, k] += K[i, a] * H[a, k]
    A = P.copy()  # (I - K H) P
    for i in range(n):
        for k in range(3):
            f = KH[i, k]
            for j in range(n):
                A[i, j] -= f * P[k, j]
    KR = np.zeros((n, d))
    for i in range(n):
        for a in range(d):
            for c in range(d):
                KR[i, a] += K[i, c] * Rt[c, a]
    Pn = A.copy()  # A (I - K H).T + K R K.T
    for i in range(n):
        for j in range(n):
            v = Pn[i, j]
            for k in range(3):
                v -= A[i, k] * KH[j, k]
            for a in range(d):
                v += KR[i, a] * K[j, a]
            Pn[i, j] = v
    if dx[0] != 0.0 or dx[1] != 0.0 or dx[2] != 0.0:
        q = _normalize(_mul(q, _exp(dx[0], dx[1], dx[2])))
    x[0], x[1], x[2], x[3] = q
    for i in range(3, n):
        x[1 + i] += dx[i]
    return Pn


@njit(cache=True)
def _fuse_gravity(x, P, g, t, gpar, row):
    """The inertial average's fusion at ``t`` as :meth:`~polnav.filter.gravity_fusion.GravityFusion._fuse_average`
    makes it without compensated samples: the next one scheduled, the variance
    (:func:`~polnav.filter.gravity.average_variance`), the direction model of ``-abar``
    (:func:`~polnav.filter.models.gravity_model`'s) and :func:`ekf_update` (no timestamp term,
    the threshold ``gpar[3]``). ``x = [q, b, c]`` and ``P`` updated in place; ``row = [t, nis,
    ratio, accepted, y (2), S's diagonal (2), the model's m (3), skipped]``."""
    g[6] = _next_fusion(g[6], t, gpar[2])
    state = (g[0], (g[1], g[2], g[3]), g[4], g[5], g[6], (g[7], g[8], g[9]), (g[10], g[11], g[12]), g[13], g[14], g[15])
    vp = (gpar[5], gpar[6], gpar[7], gpar[8], gpar[9], gpar[10], gpar[11], gpar[12], gpar[13])
    var, _ = _average_variance(state, P[3:6, 3:6], 0.0, vp)
    row[0] = t
    if var < 0.0:
        row[11] = 1.0
        return
    row[11] = 0.0
    s2 = math.sqrt(var) ** 2
    m = _unit3((-g[1], -g[2], -g[3]))
    t1, t2 = _tangent(m)
    r00, r01, r11 = _tangent_cov(t1, t2, ((s2, 0.0, 0.0), (0.0, s2, 0.0), (0.0, 0.0, s2)))
    R = np.empty((2, 2))
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = r11, -r01, -r01, r00
    params = np.array((m[0], m[1], m[2], 0.0, 0.0, 1.0, t1[0], t1[1], t1[2], t2[0], t2[1], t2[2]))
    out = row[1:8]
    Pn = ekf_update(x, P, np.zeros(3), 0.0, gpar[3], 0, params, np.zeros(0, dtype=np.int64), R, out)
    if out[2] > 0.0:
        P[:, :] = Pn
    row[8], row[9], row[10] = m


@njit(cache=True)
def gravity_blocks(state, k, t, gyro, acc, speed, ends, means, speeds):
    """The pipeline's gravity blocks (:class:`polnav.pipeline._GravityBlock`, whose docstring has
    the equations) over the samples ``t`` (n,), ``gyro`` (n, 3), ``acc`` (n, 3) or (0, 3) (none),
    ``speed`` (n,) or (0,) (none): the mean of every ``k`` accelerometer samples turned into the
    frame of the block's last, and their mean airspeed (NaN without one). ``state``: ``[count,
    Theta (3), S_a (3), sum Theta_i x a_i (3), has a last sample, its t, its rate (3), airspeed
    sum, airspeed count]`` (17,), in place. Writes the ends' sample indices, means and airspeeds
    into ``ends``, ``means``, ``speeds``; returns how many."""
    m = 0
    for s in range(t.shape[0]):
        if state[10] > 0.0:  # Theta: the previous sample's rate over the interval
            dt = t[s] - state[11]
            state[1] += state[12] * dt
            state[2] += state[13] * dt
            state[3] += state[14] * dt
        state[10], state[11], state[12], state[13], state[14] = 1.0, t[s], gyro[s, 0], gyro[s, 1], gyro[s, 2]
        if acc.shape[0] == 0:
            continue
        ax, ay, az = acc[s, 0], acc[s, 1], acc[s, 2]
        t0, t1, t2 = state[1], state[2], state[3]
        state[4] += ax
        state[5] += ay
        state[6] += az
        state[7] += t1 * az - t2 * ay
        state[8] += t2 * ax - t0 * az
        state[9] += t0 * ay - t1 * ax
        if speed.shape[0]:
            state[15] += speed[s]
            state[16] += 1.0
        state[0] += 1.0
        if state[0] < k:
            continue
        c = state[0]
        s0, s1, s2 = state[4], state[5], state[6]
        means[m, 0] = (s0 - (t1 * s2 - t2 * s1) + state[7]) / c
        means[m, 1] = (s1 - (t2 * s0 - t0 * s2) + state[8]) / c
        means[m, 2] = (s2 - (t0 * s1 - t1 * s0) + state[9]) / c
        speeds[m] = state[15] / state[16] if state[16] > 0.0 else math.nan
        ends[m] = s
        m += 1
        for i in range(10):  # (Theta too: only differences within a block count)
            state[i] = 0.0
        state[15] = state[16] = 0.0
    return m


def warm_up() -> None:
    """Load the kernels of the per-sample path (:func:`ekf_update`, :func:`gravity_blocks`) from
    numba's cache now (~0.2 s): a live stream's first update must not wait for them."""
    x = np.zeros(16)
    x[0] = 1.0
    which = np.zeros(0, dtype=np.int64)
    which.flags.writeable = False  # (the models' are read-only)
    ekf_update(x, np.eye(6), np.zeros(3), 0.0, 1.0, 0, np.array((1.0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1)), which,
               np.eye(2), np.zeros(7))
    gravity_blocks(np.zeros(17), 1.0, np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(0),
                   np.zeros(2, dtype=np.int64), np.zeros((2, 3)), np.zeros(2))
