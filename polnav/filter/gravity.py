"""The accelerometer's gravity direction: the adaptive noise of a sample, the centripetal
compensation with an airspeed, and the average in the gyro-turned body frame.

Block mode (every sample fused), with ``dev = | |a| - g | / g`` and ``rate`` the measured turn
rate (rad/s)::

    sigma = gravity_sigma_rad sqrt(1 + (dev / gravity_acc_tol_g)^2 + (rate / gravity_rate_tol_rad_s)^2)

Centripetal compensation at an airspeed ``V`` along body x: ``c = omega x (V e_x) = V [0, w_z,
-w_y]`` is subtracted, and the turn term becomes ``turn^2 = atan(dV |omega| / g)^2 + (V / g)^2
sigma_w^2`` (``dV = gravity_airspeed_sigma_m_s``, ``sigma_w^2`` the rate error across x).

Inertial mode (VQF-style): the samples are averaged, with ``c = exp(-dt / tau)``,
``W <- c W + (1 - c)``, ``abar <- abar + (1 - c) / W (a_k - abar)``, in the body frame of now
(``abar <- dR_k.T abar`` for every gyro step ``dR_k``, applied lazily at the next sample); the
average's direction is fused every ``gravity_fuse_every_s`` with the variance (rad^2, per
tangent axis)::

    sigma^2 = (avg_sigma^2 + (s2 T_c / (T_c + tau) + v2) / g^2 + dev^2 + tau^2 sigma_b^2 + turn^2)
              (1 + rho) / (1 - rho),     rho = exp(-dt_fuse / tau)

``s2``: the spread of a fast average (0.1 s) about ``abar``; ``v2``: the white part, the
spread of the samples about the fast average times ``dt / (2 tau)``; ``sigma_b``: the largest
gyro-bias standard deviation across ``abar``; ``turn = atan(V |wbar| / g) / sqrt(1 + (|wbar|
tau)^2)`` at the average rate ``wbar``. docs/filter.md derives each term.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from polnav.filter.backend import corrected_rate_s
from polnav.filter.config import FilterConfig
from polnav.filter.models import VectorModel, gravity_model, tangent_s
from polnav.filter.quaternion import inverse_matrix_s, log_s, matvec_s, normalize_s

__all__ = ["FAST_TAU_S", "GravityAverage", "GravityAverager", "average_step", "average_variance", "block_model",
           "block_sigma", "centripetal", "next_fusion", "variance_params"]

#: the time constant (s) of the fast average whose spread about the slow one is the linear
#: acceleration (faster sample-to-sample noise is treated as white)
FAST_TAU_S = 0.1

Vec3 = tuple[float, float, float]
_Q_ID = (1.0, 0.0, 0.0, 0.0)


class GravityAverage(NamedTuple):
    """The state of the inertial gravity average (immutable: a snapshot shares it)."""

    weight: float  #: ``W``, the exponential average's normalizing weight
    mean: Vec3  #: ``abar`` (body of ``t_last``, m/s^2)
    spread2: float  #: ``s2``, the fast average's weighted spread about ``abar`` (m^2/s^4)
    t_last: float  #: the time of the last sample (s)
    t_next: float  #: when the average is next fused (s)
    rate: Vec3  #: ``wbar``, the average bias-corrected body rate (rad/s)
    fast: Vec3  #: the fast average (m/s^2)
    white2: float  #: ``v2``, the white part's variance in the average (m^2/s^4)
    v_turn: float  #: the turn term's speed (m/s): the implied one, or the airspeed error
    v_comp: float  #: the compensation's average airspeed (m/s; 0 without compensation)

    def flat(self) -> np.ndarray:
        """The fields as 16 floats, as the compiled propagation takes the average."""
        W, m, s2, t_last, t_next, wb, fast, v2, ve, vc = self
        return np.array((W, *m, s2, t_last, t_next, *wb, *fast, v2, ve, vc))

    @classmethod
    def from_flat(cls, g: np.ndarray) -> GravityAverage:
        """The average from :meth:`flat`'s 16 floats."""
        v = g.tolist()
        return cls(v[0], tuple(v[1:4]), v[4], v[5], v[6], tuple(v[7:10]), tuple(v[10:13]), v[13], v[14], v[15])


def block_sigma(cfg: FilterConfig, base: float, dev: float, rate: float) -> float:
    """The block mode's direction standard deviation (rad) of an uncompensated sample."""
    return base * math.sqrt(1.0 + (dev / cfg.gravity_acc_tol_g) ** 2 + (rate / cfg.gravity_rate_tol_rad_s) ** 2)


def centripetal(cfg: FilterConfig, V: float, w_meas, b, c, P) -> tuple[Vec3, float, float]:
    """The predicted centripetal specific force ``omega x (V e_x) = V [0, w_z, -w_y]`` (body),
    ``omega`` the measured rate ``w_meas`` (default) or ``(I + C)(w_meas - b)`` with
    ``gravity_airspeed_bias_corrected``; the rate's norm; and the variance (rad^2/s^2) of the
    rate error across x: the largest eigenvalue of ``P_bb[1:, 1:]``, plus ``b_y^2 + b_z^2``
    when the bias is not removed."""
    Pb = P[4:6, 4:6]
    p, q, r = float(Pb[0, 0]), float(Pb[1, 1]), float(Pb[0, 1])
    sb2 = 0.5 * (p + q) + math.sqrt(0.25 * (p - q) ** 2 + r * r)
    if cfg.gravity_airspeed_bias_corrected:
        wx, wy, wz = corrected_rate_s(w_meas, b, c)
    else:
        wx, wy, wz = float(w_meas[0]), float(w_meas[1]), float(w_meas[2])
        sb2 += float(b[1]) ** 2 + float(b[2]) ** 2
    return (0.0, V * wz, -V * wy), math.sqrt(wx * wx + wy * wy + wz * wz), sb2


def block_model(cfg: FilterConfig, a: np.ndarray, V: float, base: float,
                cent: tuple[Vec3, float, float]) -> VectorModel | None:
    """Block mode with an airspeed: the compensated sample's gravity model (``None``: skip);
    ``cent`` is :func:`centripetal`'s result for ``V``."""
    c, wn, sb2 = cent
    g = cfg.gravity_m_s2
    ac = np.array((float(a[0]) - c[0], float(a[1]) - c[1], float(a[2]) - c[2]))
    n = float(np.linalg.norm(ac))
    dev = abs(n - g) / g
    if n == 0 or dev > cfg.gravity_max_dev_g:
        return None
    turn = math.atan(cfg.gravity_airspeed_sigma_m_s * wn / g)
    var = base * base * (1.0 + (dev / cfg.gravity_acc_tol_g) ** 2) + turn * turn + (V / g) ** 2 * sb2
    return gravity_model(ac, math.sqrt(var))


def average_step(s, rot, a: Vec3, t: float, v_turn: float, v_comp: float, tau: float) -> tuple:
    """The average ``s`` (a :class:`GravityAverage`'s fields) with the sample ``a`` taken at
    ``t`` (module docstring), ``rot`` the body rotation since the last sample (quaternion
    tuple), ``v_turn`` and ``v_comp`` its turn-term speed and compensation airspeed, ``tau`` the
    average's time constant: the new fields. Plain float arithmetic, also compiled into
    :mod:`polnav.filter.propagation`."""
    ax, ay, az = a
    W0, m0, s2, t_last, t_next, wb, fast, v2, ve, vc = s
    ds = max(t - t_last, 0.0)
    c = math.exp(-ds / tau)
    # turn the averages into the body frame of now; the mean bias-corrected rate since the last
    # sample joins the rate average
    rot = normalize_s(rot)
    Rt = inverse_matrix_s(rot)
    mx, my, mz = matvec_s(Rt, m0)
    fast = matvec_s(Rt, fast)
    ux, uy, uz = matvec_s(Rt, wb)
    rx, ry, rz = log_s(rot)
    k = (1.0 - c) / ds if ds > 0 else 0.0
    wb = (c * ux + k * rx, c * uy + k * ry, c * uz + k * rz)
    W = c * W0 + (1.0 - c)
    k = (1.0 - c) / W
    # the fast average (vibration removed) and the raw spread about it
    cf = math.exp(-ds / FAST_TAU_S)
    ex, ey, ez = ax - fast[0], ay - fast[1], az - fast[2]
    fast = (fast[0] + (1.0 - cf) * ex, fast[1] + (1.0 - cf) * ey, fast[2] + (1.0 - cf) * ez)
    v2 = c * v2 + (1.0 - c) * (ex * ex + ey * ey + ez * ez) * ds / (2.0 * tau)
    dx, dy, dz = ax - mx, ay - my, az - mz
    mx, my, mz = mx + k * dx, my + k * dy, mz + k * dz
    dx, dy, dz = fast[0] - mx, fast[1] - my, fast[2] - mz
    s2 = c * s2 + (1.0 - c) * (dx * dx + dy * dy + dz * dz)
    ve, vc = ve + k * (v_turn - ve), vc + k * (v_comp - vc)
    return W, (mx, my, mz), s2, t, t_next, wb, fast, v2, ve, vc


class GravityAverager:
    """The inertial mode's average: :attr:`state` (a :class:`GravityAverage`, ``None`` before
    the first sample) and :attr:`rot`, the body rotation since the last sample (quaternion
    tuple, body then -> body now), which the filter's propagation multiplies in."""

    __slots__ = ("_vp", "cfg", "rot", "state")

    def __init__(self, cfg: FilterConfig) -> None:
        self.cfg = cfg
        self._vp = variance_params(cfg)
        self.state: GravityAverage | None = None
        self.rot = _Q_ID

    def snapshot(self) -> tuple[GravityAverage | None, tuple]:
        return self.state, self.rot

    def restore(self, snap: tuple[GravityAverage | None, tuple]) -> None:
        self.state, self.rot = snap

    def add(self, a: Vec3, t: float, rate0: Vec3, v_turn: float, v_comp: float) -> GravityAverage:
        """Add the sample ``a`` (body, now, compensated) taken at ``t``; ``rate0``: the
        bias-corrected rate, used when the average starts; ``v_turn``, ``v_comp``: the
        sample's turn-term speed and compensation airspeed. Returns the new state."""
        s = self.state
        if s is None:
            ax, ay, az = a
            new = GravityAverage(1.0, (ax, ay, az), 0.0, t, t + self.cfg.gravity_fuse_every, rate0,
                                 (ax, ay, az), 0.0, v_turn, v_comp)
        else:
            new = GravityAverage(*average_step(s, self.rot, a, t, v_turn, v_comp, self.cfg.gravity_tau_s))
        self.state = new
        self.rot = _Q_ID
        return new

    def due(self, t: float) -> bool:
        """Whether the average is due for a fusion at ``t``; if so, the next one is scheduled."""
        s = self.state
        if t < s.t_next - 1e-9:
            return False
        self.state = s._replace(t_next=next_fusion(s.t_next, t, self.cfg.gravity_fuse_every))
        return True

    def variance(self, P_bb: np.ndarray, comp_rate_var: float) -> tuple[float, float] | None:
        """The direction variance (rad^2) of the average and its deviation from 1 g
        (:func:`average_variance`), or ``None`` when the average is zero or beyond
        ``gravity_max_dev_g``. ``P_bb``: the gyro bias covariance; ``comp_rate_var``: the rate
        variance across x of the compensation (:func:`centripetal`)."""
        var, dev = average_variance(self.state, P_bb.tolist(), comp_rate_var, self._vp)
        return None if var < 0 else (var, dev)


def variance_params(cfg: FilterConfig) -> tuple[float, ...]:
    """:func:`average_variance`'s constants from the configuration: ``(g, max_dev, tau,
    implied speed, sigma, rate_tol, inflation, avg_sigma, corr_share)``."""
    return (float(cfg.gravity_m_s2), float(cfg.gravity_max_dev_g), float(cfg.gravity_tau_s),
            float(cfg.gravity_implied_speed_m_s), float(cfg.gravity_sigma_rad), float(cfg.gravity_rate_tol_rad_s),
            float(cfg.gravity_inflation), float(cfg.gravity_avg_sigma_rad), float(cfg.gravity_corr_share))


def next_fusion(t_next: float, t: float, every: float) -> float:
    """The time of the average's next fusion after one due at ``t`` (scheduled for ``t_next``)."""
    return max(t_next + every, t + 0.5 * every)


def average_variance(s, P_bb, comp_rate_var: float, vp) -> tuple[float, float]:
    """The direction variance (rad^2, module docstring) of the average ``s`` (a
    :class:`GravityAverage`'s fields) and its deviation from 1 g; the variance ``-1`` when the
    average is zero or beyond ``max_dev``. ``P_bb``: the gyro bias covariance (3x3, indexed
    ``[i][j]``), ``vp``: :func:`variance_params`. Plain float arithmetic, also compiled into
    :mod:`polnav.filter.propagation`."""
    g, max_dev, tau, implied_speed, sigma, rate_tol, infl, avg_sigma, corr_share = vp
    _, (mx, my, mz), s2, _, _, wb, _, v2, ve, vc = s
    n = math.sqrt(mx * mx + my * my + mz * mz)
    dev = abs(n - g) / g
    if n == 0 or dev > max_dev:
        return -1.0, dev
    # the bias error across the average (a bias along it does not tilt it)
    (ax, ay, az), (bx, by, bz) = tangent_s((mx / n, my / n, mz / n))
    r0, r1, r2 = P_bb[0], P_bb[1], P_bb[2]
    pa = (r0[0] * ax + r0[1] * ay + r0[2] * az, r1[0] * ax + r1[1] * ay + r1[2] * az, r2[0] * ax + r2[1] * ay + r2[2] * az)
    pb = (r0[0] * bx + r0[1] * by + r0[2] * bz, r1[0] * bx + r1[1] * by + r1[2] * bz, r2[0] * bx + r2[1] * by + r2[2] * bz)
    saa = ax * pa[0] + ay * pa[1] + az * pa[2]
    sab = 0.5 * ((ax * pb[0] + ay * pb[1] + az * pb[2]) + (bx * pa[0] + by * pa[1] + bz * pa[2]))
    sbb = bx * pb[0] + by * pb[1] + bz * pb[2]
    # the larger eigenvalue of T.T P_bb T, in closed form
    sb2 = 0.5 * (saa + sbb) + math.sqrt((0.5 * (saa - sbb)) ** 2 + sab * sab)
    wn = math.sqrt(wb[0] ** 2 + wb[1] ** 2 + wb[2] ** 2)
    if ve == implied_speed:  # no compensated sample
        turn = math.atan(sigma * wn / rate_tol)
    else:
        turn = math.atan(ve * wn / g)
    turn /= math.sqrt(1.0 + (wn * tau) ** 2)
    var = (avg_sigma**2 + (s2 * corr_share + v2) / (g * g) + dev * dev + tau * tau * sb2 + turn * turn) * infl
    if vc > 0:
        var += (vc / g) ** 2 * comp_rate_var * infl
    return var, dev
