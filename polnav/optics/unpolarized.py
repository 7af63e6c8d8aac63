"""Unpolarized light reflected by a metal: its degree of polarization and the incidence that
gives it (the shape-from-polarization step of the mirror calibration, thesis section 4.2.2)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.optics.fresnel import _w, check_index, check_real, fresnel_reflectance

__all__ = ["incidence_from_unpolarized_dop", "max_unpolarized_dop", "unpolarized_reflection_dop"]

_DOP_SLACK = 1e-12  # a DoP this far outside the branch's range is rounding
_TABLE_SIZE = 16385  # points of the inverse's table (linear interpolation to ~5e-9 rad)
_NEWTON_STEPS = 1  # ... and one Newton step squares that error


def _dop_terms(n: NDArray, t: NDArray) -> tuple[NDArray, NDArray]:
    """DoP ``(Rs - Rp)/(Rs + Rp)`` of reflected unpolarized light and its derivative in ``t``,
    in real arithmetic (fast per pixel): with ``w = a + ib``, ``n^2 = mr + i mi``, ``c = cos t``,
    ``Rs = ((c - a)^2 + b^2) / ((c + a)^2 + b^2)``,
    ``Rp = ((mr c - a)^2 + (mi c - b)^2) / ((mr c + a)^2 + (mi c + b)^2)`` and
    ``dw/dt = -sin t cos t / w``."""
    c, s = np.cos(t), np.sin(t)
    m = n * n
    mr, mi = m.real, m.imag
    w = _w(n, t)
    a, b = w.real, w.imag
    dc = -s
    with np.errstate(divide="ignore", invalid="ignore"):
        g = s * c / (a * a + b * b)
        da, db = -g * a, g * b
        ps, qs = c - a, c + a
        Ns, Ds = ps * ps + b * b, qs * qs + b * b
        dNs = 2 * (ps * (dc - da) + b * db)
        dDs = 2 * (qs * (dc + da) + b * db)
        pr, pi_, qr, qi = mr * c - a, mi * c - b, mr * c + a, mi * c + b
        Np, Dp = pr * pr + pi_ * pi_, qr * qr + qi * qi
        dNp = 2 * (pr * (mr * dc - da) + pi_ * (mi * dc - db))
        dDp = 2 * (qr * (mr * dc + da) + qi * (mi * dc + db))
        R_s, R_p = Ns / Ds, Np / Dp
        dR_s = (dNs * Ds - Ns * dDs) / (Ds * Ds)
        dR_p = (dNp * Dp - Np * dDp) / (Dp * Dp)
        tot = R_s + R_p
        return (R_s - R_p) / tot, 2 * (R_p * dR_s - R_s * dR_p) / (tot * tot)


def unpolarized_reflection_dop(n_complex: ArrayLike, incidence_rad: ArrayLike) -> NDArray[np.float64]:
    """Degree of polarization ``(Rs - Rp)/(Rs + Rp)`` of unpolarized light after reflection
    from air onto ``n_complex`` at ``incidence_rad`` (broadcast). It is >= 0 and the reflected
    AoP is along s (perpendicular to the plane of incidence). 0 at normal and grazing incidence,
    largest at :func:`max_unpolarized_dop` (1 at Brewster's angle for a dielectric)."""
    R_s, R_p, _ = fresnel_reflectance(n_complex, incidence_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (R_s - R_p) / (R_s + R_p)


def _scalar_index(n_complex: ArrayLike) -> complex:
    n = check_index(n_complex)
    if n.ndim != 0:
        raise PolnavError(f"n_complex must be a single complex index here, got shape {n.shape}")
    if n == 1:
        raise PolnavError("n_complex = 1 does not reflect: no degree of polarization to invert")
    return complex(n)


@lru_cache(maxsize=32)
def _branch(n: complex) -> tuple[float, float, NDArray, NDArray]:
    """``(t_max, dop_max, t_table, dop_table)`` of the monotonic branch ``[0, t_max]``."""
    nn = np.asarray(n, dtype=np.complex128)
    lo, hi = 0.0, np.pi / 2  # bisection on the sign of the analytic derivative (unimodal DoP)
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        if _dop_terms(nn, np.asarray(mid))[1] > 0:
            lo = mid
        else:
            hi = mid
    t_max = 0.5 * (lo + hi)
    t_tab = np.linspace(0.0, t_max, _TABLE_SIZE)
    d_tab = _dop_terms(nn, t_tab)[0]
    d_tab[0] = 0.0
    if not np.all(np.diff(d_tab) > 0):
        raise PolnavError(f"the reflected DoP of index {n} is not monotonic below its maximum; cannot invert it")
    d_max = float(d_tab[-1])
    v_tab = _branch_coordinate(d_tab, d_max)
    for a in (t_tab, v_tab):
        a.flags.writeable = False
    return float(t_max), d_max, t_tab, v_tab


def _branch_coordinate(d: NDArray, d_max: float) -> NDArray:
    """``(2/pi) asin(sqrt(d / d_max))``: ``t`` is close to linear in it at both ends of the branch
    (``d ~ t^2`` near 0, ``d_max - d ~ (t_max - t)^2`` near the top)."""
    return (2 / np.pi) * np.arcsin(np.sqrt(np.clip(d / d_max, 0.0, 1.0)))


def max_unpolarized_dop(n_complex: ArrayLike) -> tuple[float, float]:
    """``(incidence_rad, dop)`` at the maximum of :func:`unpolarized_reflection_dop` over
    ``[0, pi/2]``: the end of the branch that :func:`incidence_from_unpolarized_dop` inverts.
    Aluminium: 79.84 deg, 0.2575 (close to, not at, its principal angle 79.86 deg); a dielectric
    with ``n > 1``: Brewster's angle, 1. ``n_complex`` is one index."""
    t_max, d_max, _, _ = _branch(_scalar_index(n_complex))
    return t_max, d_max


def incidence_from_unpolarized_dop(dop: ArrayLike, n_complex: ArrayLike) -> NDArray[np.float64]:
    """Incidence angle (radians) at which unpolarized light reflects from ``n_complex`` with the
    degree of polarization ``dop``: the inverse of :func:`unpolarized_reflection_dop` on its
    monotonic branch ``[0, t_max]`` (``t_max``, ``dop_max`` from :func:`max_unpolarized_dop`).

    ``dop`` in ``[0, dop_max]`` maps to ``[0, t_max]`` (values within 1e-12 outside, rounding,
    are clipped); any other value (noise can push a measured DoP above ``dop_max``) or NaN gives
    NaN: clip first if the branch end is wanted. Vectorized: a 16385-point table (interpolated
    in ``asin(sqrt(dop / dop_max))``, in which the angle is nearly linear at both ends) gives the
    angle to about 5e-9 rad and one Newton step on the analytic derivative, kept inside the
    table's bracket, brings it to about 1e-12 rad. Where ``dop`` is flat the inverse itself is
    ill-conditioned and rounding dominates: near normal incidence (``dop ~ t^2``: about 1e-10 rad
    at 1e-5 rad, up to ~1e-7 rad for a rounding-level ``dop``) and close to ``dop_max``.
    The other branch, ``[t_max, pi/2]``, is not returned. ``n_complex`` is one index.
    """
    nn = _scalar_index(n_complex)
    _, d_max, t_tab, v_tab = _branch(nn)
    d = check_real(dop, "dop")
    ok = (d >= -_DOP_SLACK) & (d <= d_max + _DOP_SLACK)  # False for NaN
    dd = np.where(ok, np.clip(d, 0.0, d_max), 0.0)
    v = _branch_coordinate(dd, d_max)
    k = np.clip(np.searchsorted(v_tab, v), 1, v_tab.size - 1)
    lo, hi = t_tab[k - 1], t_tab[k]
    x = np.interp(v, v_tab, t_tab)
    n = np.asarray(nn, dtype=np.complex128)
    for _ in range(_NEWTON_STEPS):
        f, df = _dop_terms(n, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(df > 0, (f - dd) / df, 0.0)
        x = np.clip(x - np.nan_to_num(step), lo, hi)
    return np.where(ok, x, np.nan)
