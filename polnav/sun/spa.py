"""Solar position: the NREL Solar Position Algorithm (SPA), vectorized in numpy.

Source: I. Reda and A. Andreas, *Solar Position Algorithm for Solar Radiation Applications*,
NREL/TP-560-34302 (2003, revised 2008); also Solar Energy 76(5), 577-589 (2004) and its
corrigendum 81(6), 838 (2007). "§" numbers below are the steps of the report's procedure
(its section 3); the periodic terms are its Tables A4.2 (Earth) and A4.3 (nutation). SPA's
stated uncertainty is +/-0.0003 deg for the years -2000 to 6000.

Frames and units (docs/conventions.md):

* time: UTC (see :mod:`polnav.timeconv` for the accepted forms). SPA wants UT1; UTC is used
  for it, as pvlib does (``|UT1 - UTC| < 0.9 s``, at most 0.004 deg of hour angle).
* ``lat_deg``: geodetic latitude, degrees north, -90..90. ``lon_deg``: degrees **east**,
  -180..180 (0..360 is refused rather than guessed). ``alt_m``: metres above mean sea level.
* out: topocentric ``zenith_deg`` 0..180 from the local vertical, ``azimuth_deg`` 0..360 from
  north toward east, ``elevation_deg = 90 - zenith_deg``; the sun vector is NED,
  ``[sin z cos a, sin z sin a, -cos z]``.

Every argument is a scalar or an array, and all of them broadcast together (times ``(T, 1)``
against places ``(P,)`` give ``(T, P)``). The time-only part of SPA (§3.1 to §3.10) runs once per
element of the broadcast of ``time`` and ``delta_t_s`` only, so a time grid against many places
pays it once per time.

The periodic sums are matrix products of precomputed weights with the cosines and sines of a
``(n_frequencies, n_times)`` argument matrix (cosines and sines from ``tan`` of the half angle),
in chunks spread over :mod:`polnav.parallel`'s threads; the topocentric part (§3.11 to §3.15)
uses direction-cosine algebra, with the elevation from ``arctan2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.geometry import direction_ned
from polnav.parallel import map_chunks
from polnav.sun._tables import EARTH_GROUPS, EARTH_TERMS, EPS0_POLY, NUTATION_TERMS, X_POLY
from polnav.sun.delta_t import delta_t_espenak_meeus
from polnav.timeconv import to_posix_seconds

__all__ = [
    "SPA_ATMOS_REFRACT_DEG",
    "SUN_RADIUS_DEG",
    "SolarPosition",
    "solar_position",
]

#: SPA's atmospheric refraction at sunrise and sunset, degrees (the report's ``atmos_refract``).
SPA_ATMOS_REFRACT_DEG = 0.5667
#: Radius of the sun's disc, degrees (SPA §3.14: refraction applies above -(this + 0.5667)).
SUN_RADIUS_DEG = 0.26667



def _earth_matrices():
    """Table A4.2 regrouped by frequency, for ``S = W @ [r; t r] + s0`` (13 sums L0..R4).

    Terms of one frequency ``C`` share ``cos(C jme)`` and ``sin(C jme)`` (195 terms, 98
    frequencies): ``A cos(B + C jme) = A cos B (2r - 1) - A sin B (2 t r)`` with
    ``t = tan(C jme / 2)``, ``r = 1 / (1 + t^2)``.
    """
    tables = [np.array(EARTH_TERMS[g].split(), dtype=np.float64).reshape(-1, 3) for g in EARTH_GROUPS]
    freqs = np.unique(np.concatenate([tab[:, 2] for tab in tables]))
    nf = len(freqs)
    weights = np.zeros((len(tables), 2 * nf))
    offset = np.zeros((len(tables), 1))
    for g, tab in enumerate(tables):
        f = np.searchsorted(freqs, tab[:, 2])
        a_cos, a_sin = tab[:, 0] * np.cos(tab[:, 1]), tab[:, 0] * np.sin(tab[:, 1])
        np.add.at(weights[g], f, 2.0 * a_cos)
        np.add.at(weights[g], nf + f, -2.0 * a_sin)
        offset[g] = -a_cos.sum()
    return 0.5 * freqs, weights, offset


_EARTH_HALF_FREQ, _EARTH_WEIGHTS, _EARTH_OFFSET = _earth_matrices()
del _earth_matrices

_NUT = np.array(NUTATION_TERMS.split(), dtype=np.float64).reshape(-1, 9)
#: (63, 5): half the argument in radians per degree of X0..X4.
_NUT_Y_HALF_RAD = _NUT[:, :5] * (np.pi / 360.0)
#: (4, 126) weights on [t r; r] giving sum a sin, sum b sin, sum c cos, sum d cos (with offset),
#: where t = tan(arg / 2), r = 1 / (1 + t^2): sin = 2 t r, cos = 2 r - 1.
_NUT_WEIGHTS = np.zeros((4, 2 * len(_NUT)))
_NUT_WEIGHTS[0:2, :len(_NUT)] = 2.0 * _NUT[:, 5:7].T
_NUT_WEIGHTS[2:4, len(_NUT):] = 2.0 * _NUT[:, 7:9].T
_NUT_OFFSET = np.array([0.0, 0.0, *(-_NUT[:, 7:9].sum(axis=0))])[:, None]
_DEG = np.pi / 180.0
_TWO_PI = 2.0 * np.pi
_J2000_POSIX = 946728000.0  # JD 2451545.0 = 2000-01-01T12:00:00, here on the UT scale
_EARTH_RADIUS_M = 6378140.0  # §3.12
_FLATTENING_RATIO = 0.99664719  # b/a, §3.12
_REFRACTION_LIMIT_DEG = -(SUN_RADIUS_DEG + SPA_ATMOS_REFRACT_DEG)
# Valid ranges (NREL report section 1 for the years; the rest are sanity bounds on user input).
_SPA_FIRST_POSIX = float(np.datetime64("-2000-01-01T00:00:00", "s").astype(np.int64))
_SPA_END_POSIX = float(np.datetime64("6001-01-01T00:00:00", "s").astype(np.int64))

_SERIES_CHUNK = 1024     # times per (terms x times) matrix of the periodic sums (1.6 MB, in L2)
_TIME_CHUNK = 16384      # times per task of the time-only step (per-time vectors)
_POSITION_CHUNK = 16384  # positions per task of the topocentric step


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SolarPosition:
    """Topocentric solar position, arrays of the broadcast shape of the inputs (0-d for scalars).

    ``zenith_deg``: from the local vertical, 0..180, refraction-corrected when asked;
    ``azimuth_deg``: from north toward east, [0, 360); ``elevation_deg = 90 - zenith_deg``.
    """

    zenith_deg: NDArray[np.float64]
    azimuth_deg: NDArray[np.float64]
    elevation_deg: NDArray[np.float64]

    @property
    def sun_ned(self) -> NDArray[np.float64]:
        """Unit vector toward the sun in NED, ``[sin z cos a, sin z sin a, -cos z]``, shape ``(..., 3)``."""
        return direction_ned(np.radians(self.zenith_deg), np.radians(self.azimuth_deg))


def solar_position(
    time,
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    alt_m: ArrayLike = 0.0,
    pressure_hpa: ArrayLike = 1013.25,
    temperature_c: ArrayLike = 12.0,
    delta_t_s: ArrayLike | None = None,
    refraction: bool = True,
) -> SolarPosition:
    """Topocentric sun zenith and azimuth by the NREL SPA (Reda & Andreas, NREL/TP-560-34302).

    Parameters (all broadcast together):

    * ``time``: UTC; an ISO 8601 string with a zone, an aware ``datetime``,
      ``numpy.datetime64`` (taken as UTC), POSIX seconds, or arrays of these; years -2000..6000.
    * ``lat_deg``: geodetic latitude, degrees north, [-90, 90].
    * ``lon_deg``: longitude, degrees east, [-180, 180].
    * ``alt_m``: height above mean sea level, metres, [-1000, 100000].
    * ``pressure_hpa``: mean local air pressure, hPa (= mbar), [0, 1200], and
      ``temperature_c``: mean air temperature, deg C, [-100, 80]; used only by the refraction.
    * ``delta_t_s``: TT - UT1 in seconds. ``None`` takes the Espenak & Meeus polynomials
      (:func:`~polnav.sun.delta_t.delta_t_espenak_meeus`, as ``pvlib.spa.calculate_deltat``).
    * ``refraction``: apply SPA's refraction correction (§3.14) where the sun's geometric
      elevation is at least ``-(0.26667 + 0.5667)`` deg, with SPA's ``atmos_refract = 0.5667``;
      ``False`` gives the geometric (airless) topocentric position.

    Returns a :class:`SolarPosition` (zenith, azimuth from north toward east, elevation; deg).
    Raises :class:`~polnav.errors.PolnavError` naming the argument for a value out of range, a
    NaN, a time without a zone, or shapes that do not broadcast.
    """
    t = to_posix_seconds(time)
    if t.size and (t.min() < _SPA_FIRST_POSIX or t.max() >= _SPA_END_POSIX):
        bad = t[(t < _SPA_FIRST_POSIX) | (t >= _SPA_END_POSIX)].flat[0]
        raise PolnavError(f"time {bad} s (POSIX) is outside SPA's years -2000..6000")
    lat = _checked("lat_deg", lat_deg, -90.0, 90.0, "degrees north")
    lon = _checked("lon_deg", lon_deg, -180.0, 180.0,
                   "degrees east; wrap 0..360 values with ((lon + 180) % 360) - 180")
    alt = _checked("alt_m", alt_m, -1000.0, 100000.0, "metres above mean sea level")
    pressure = _checked("pressure_hpa", pressure_hpa, 0.0, 1200.0,
                        "hPa (mbar); a value near 101325 is in Pa, divide by 100")
    temp = _checked("temperature_c", temperature_c, -100.0, 80.0, "degrees Celsius")
    if delta_t_s is None:
        dt = delta_t_espenak_meeus(t)
    else:
        dt = _checked("delta_t_s", delta_t_s, -86400.0, 86400.0, "seconds, TT - UT1")
    if not isinstance(refraction, (bool, np.bool_)):
        raise PolnavError(f"refraction must be True or False, got {refraction!r}")

    args = {"time": t, "delta_t_s": dt, "lat_deg": lat, "lon_deg": lon, "alt_m": alt,
            "pressure_hpa": pressure, "temperature_c": temp}
    try:
        shape = np.broadcast_shapes(*(a.shape for a in args.values()))
    except ValueError:
        shapes = ", ".join(f"{k} {v.shape}" for k, v in args.items())
        raise PolnavError(f"argument shapes do not broadcast together: {shapes}") from None

    # Time-only part, once per element of broadcast(time, delta_t).
    tshape = np.broadcast_shapes(t.shape, dt.shape)
    geo = _geocentric(_flat(t, tshape), _flat(dt, tshape))

    # Topocentric part, once per position.
    n = int(np.prod(shape))
    ins = [_flat(g.reshape(tshape), shape) for g in geo]
    ins += [_flat(a, shape) for a in (lat, lon, alt, pressure, temp)]
    zen = np.empty(n)
    az = np.empty(n)

    def work(i0: int, i1: int) -> None:
        zen[i0:i1], az[i0:i1] = _topocentric(*(a[i0:i1] for a in ins), refraction=bool(refraction))

    map_chunks(work, n, _POSITION_CHUNK)
    zen = zen.reshape(shape)
    return SolarPosition(zenith_deg=zen, azimuth_deg=az.reshape(shape), elevation_deg=np.asarray(90.0 - zen))


def _checked(name: str, value, lo: float, hi: float, units: str) -> NDArray[np.float64]:
    """``value`` as a float64 array, or a PolnavError naming ``name`` if non-finite or outside [lo, hi]."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise PolnavError(f"{name} must be a number or an array of numbers ({units}), got {value!r}") from None
    finite = np.isfinite(a)
    if not finite.all():
        idx = np.unravel_index(np.flatnonzero(~finite)[0], a.shape) if a.ndim else ()
        where = f"{name}[{', '.join(map(str, idx))}]" if a.ndim else name
        raise PolnavError(f"{where} is {a[idx]}: {name} must be finite ({units})")
    if a.size and (a.min() < lo or a.max() > hi):
        bad = (a < lo) | (a > hi)
        idx = np.unravel_index(np.flatnonzero(bad)[0], a.shape) if a.ndim else ()
        where = f"{name}[{', '.join(map(str, idx))}]" if a.ndim else name
        raise PolnavError(f"{where} = {a[idx]} is outside [{lo:g}, {hi:g}] ({units})")
    return a


def _flat(a: NDArray, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``a`` broadcast to ``shape``, as a contiguous 1-D array (a view when already so)."""
    if a.shape == shape:
        return np.ascontiguousarray(a).reshape(-1)
    return np.broadcast_to(a, shape).reshape(-1)  # copies


#: OpenBLAS runs a GEMM on one thread when m * n * k <= 4 * 65536 (its GEMM_MULTITHREAD_THRESHOLD
#: times SMP_THRESHOLD_MIN); above that it starts its own threads, which fight the worker threads
#: here and halve the speed on a 2-core machine.
_BLAS_SINGLE_THREAD_MNK = 262144


def _matmul(w: NDArray, x: NDArray) -> NDArray:
    """``w @ x`` in column blocks small enough for the BLAS to stay on the calling thread."""
    m, k = w.shape
    n = x.shape[1]
    step = max(16, _BLAS_SINGLE_THREAD_MNK // (m * k))
    if n <= step:
        return w @ x
    out = np.empty((m, n))
    for j in range(0, n, step):
        np.matmul(w, x[:, j:j + step], out=out[:, j:j + step])
    return out


def _sincos(x: NDArray) -> tuple[NDArray, NDArray]:
    """``sin x, cos x`` from ``t = tan(x/2)`` (numpy's SIMD tan; see the module notes)."""
    t = np.tan(0.5 * x)
    r = 1.0 / (1.0 + t * t)
    return 2.0 * t * r, 2.0 * r - 1.0


def _earth_heliocentric(jme: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Earth heliocentric longitude L, latitude B (rad) and radius R (AU) (§3.2) for a
    1-D chunk of ``jme`` (Julian ephemeris millennia from J2000.0)."""
    nf = _EARTH_HALF_FREQ.size
    tr = np.empty((2 * nf, jme.size))
    t = np.multiply.outer(_EARTH_HALF_FREQ, jme)
    np.tan(t, out=t)
    r = tr[:nf]
    np.multiply(t, t, out=r)
    r += 1.0
    np.reciprocal(r, out=r)
    np.multiply(t, r, out=tr[nf:])
    s = _matmul(_EARTH_WEIGHTS, tr)
    s += _EARTH_OFFSET  # (13, n): L0..L5, B0, B1, R0..R4, each sum A cos(B + C jme)
    lon = s[5].copy()
    for k in (4, 3, 2, 1, 0):
        lon *= jme
        lon += s[k]
    lat = s[7] * jme + s[6]
    rad = s[12].copy()
    for k in (11, 10, 9, 8):
        rad *= jme
        rad += s[k]
    return lon * 1e-8, lat * 1e-8, rad * 1e-8


def _nutation_arguments(jce: NDArray) -> NDArray:
    """X0..X4 of §3.4 (degrees, reduced modulo 360), shape ``(5, n)``."""
    x = X_POLY[:, 3:4] * jce
    for k in (2, 1, 0):
        x += X_POLY[:, k:k + 1]
        if k:
            x *= jce
    x %= 360.0  # the Yi are integers, so this changes no argument modulo 360 deg
    return x


def _nutation(jce: NDArray, x: NDArray) -> tuple[NDArray, NDArray]:
    """Nutation in longitude and in obliquity, degrees (§3.4), for a 1-D chunk of ``jce`` and
    its :func:`_nutation_arguments` ``x``."""
    nt = len(_NUT)
    tr = np.empty((2 * nt, jce.size))
    t = _matmul(_NUT_Y_HALF_RAD, x)  # (63, n): half the arguments, rad
    np.tan(t, out=t)
    r = tr[nt:]
    np.multiply(t, t, out=r)
    r += 1.0
    np.reciprocal(r, out=r)
    np.multiply(t, r, out=tr[:nt])
    ps = _matmul(_NUT_WEIGHTS, tr)
    ps += _NUT_OFFSET  # sum a sin, sum b sin, sum c cos, sum d cos (0.0001 arcsec)
    dpsi = (ps[0] + jce * ps[1]) / 36e6
    deps = (ps[2] + jce * ps[3]) / 36e6
    return dpsi, deps


def _geocentric(t: NDArray, dt: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Time-only SPA (§3.1 to §3.10, §3.12): for 1-D POSIX seconds ``t`` and Delta T ``dt``,
    the Greenwich apparent hour angle ``nu - alpha`` (rad, §3.11 with lon = 0), sin and cos of
    the geocentric declination (§3.10), and sin of the equatorial horizontal parallax (§3.12).
    """
    n = t.size
    out = np.empty((4, n))

    def work(i0: int, i1: int) -> None:
        d = (t[i0:i1] - _J2000_POSIX) / 86400.0  # JD - 2451545 (UT), §3.1
        jc = d / 36525.0
        jce = (d + dt[i0:i1] / 86400.0) / 36525.0
        jme = jce / 10.0
        x = _nutation_arguments(jce)
        lon, lat, rad, dpsi, deps = np.empty((5, d.size))
        for j0 in range(0, d.size, _SERIES_CHUNK):
            j = slice(j0, j0 + _SERIES_CHUNK)
            lon[j], lat[j], rad[j] = _earth_heliocentric(jme[j])
            dpsi[j], deps[j] = _nutation(jce[j], x[:, j])
        u = jme / 10.0
        eps0 = np.full(u.shape, EPS0_POLY[-1])
        for c in EPS0_POLY[-2::-1]:
            eps0 *= u
            eps0 += c
        eps = (eps0 / 3600.0 + deps) * _DEG  # true obliquity, §3.5
        dtau = -20.4898 / (3600.0 * rad)  # aberration, deg, §3.6
        lam = lon + np.pi + (dpsi + dtau) * _DEG  # Theta + dpsi + dtau, §3.3, §3.7
        beta = -lat  # §3.3
        # Mean sidereal time (§3.8) with 360.98564736629 d split as 360 frac(d) + 0.98564736629 d.
        nu0 = (280.46061837 + 360.0 * (d - np.floor(d)) + 0.98564736629 * d
               + jc * jc * (0.000387933 - jc / 38710000.0))
        s_eps, c_eps = _sincos(eps)
        nu = nu0 + dpsi * c_eps  # apparent sidereal time, §3.8
        s_lam, c_lam = _sincos(lam)
        s_beta, c_beta = _sincos(beta)
        alpha = np.arctan2(s_lam * c_eps - (s_beta / c_beta) * s_eps, c_lam)  # §3.9
        s_dec = s_beta * c_eps + c_beta * s_eps * s_lam  # §3.10
        ha = nu * _DEG - alpha
        ha -= _TWO_PI * np.round(ha / _TWO_PI)
        out[0, i0:i1] = ha
        out[1, i0:i1] = s_dec
        out[2, i0:i1] = np.sqrt(1.0 - s_dec * s_dec)  # |dec| < 24 deg: no cancellation
        xi = (8.794 / 3600.0 * _DEG) / rad  # equatorial horizontal parallax, about 4.3e-5 rad, §3.12
        out[3, i0:i1] = xi - xi * xi * xi / 6.0  # sin(xi) to 1e-24

    map_chunks(work, n, _TIME_CHUNK)
    return out[0], out[1], out[2], out[3]


def _topocentric(ha0, s_dec, c_dec, s_xi, lat, lon, alt, pressure, temp, *, refraction: bool):
    """Topocentric zenith and azimuth (deg) of one chunk of positions (§3.11 to §3.15).

    §3.12 gives the parallax in right ascension ``dalpha`` and the topocentric declination
    ``dec'``; with ``H' = H - dalpha`` (§3.13) the sun's direction in the horizontal frame has
    west, south and up components proportional to ``cos dec' sin H'``,
    ``cos dec' cos H' sin phi - sin dec' cos phi`` and ``sin phi sin dec' + cos phi cos dec' cos H'``,
    whose angles are the elevation (§3.14) and the astronomers' azimuth (§3.15).
    """
    s_phi, c_phi = _sincos(lat * _DEG)
    q = 1.0 / np.hypot(c_phi, _FLATTENING_RATIO * s_phi)  # u = arctan(0.99664719 tan phi), §3.12
    h = alt / _EARTH_RADIUS_M
    x = c_phi * (q + h)  # cos u + h cos phi
    y = s_phi * (_FLATTENING_RATIO * _FLATTENING_RATIO * q + h)  # 0.99664719 sin u + h sin phi
    s_h, c_h = _sincos(ha0 + lon * _DEG)  # local hour angle H, §3.11
    xs = x * s_xi
    num = -xs * s_h
    den = c_dec - xs * c_h  # > 0: cos dec > 0.9, x sin xi < 5e-5
    rr = 1.0 / np.hypot(num, den)
    c_da = den * rr  # cos and sin of the parallax in right ascension, §3.12
    s_da = num * rr
    sd_top = (s_dec - y * s_xi) * c_da  # tan dec' = sd_top / den, §3.12
    s_hp = s_h * c_da - c_h * s_da  # sin and cos of H' = H - dalpha, §3.13
    c_hp = c_h * c_da + s_h * s_da
    west = den * s_hp
    south = den * c_hp * s_phi - sd_top * c_phi
    up = sd_top * s_phi + den * c_phi * c_hp
    e0 = np.arctan2(up, np.hypot(west, south)) * (1.0 / _DEG)  # §3.14, without refraction
    if refraction:
        ec = np.maximum(e0, _REFRACTION_LIMIT_DEG)
        de = ((pressure / 1010.0) * (283.0 / (273.0 + temp)) * (1.02 / 60.0)
              / np.tan((ec + 10.3 / (ec + 5.11)) * _DEG))  # §3.14
        e = np.where(e0 >= _REFRACTION_LIMIT_DEG, e0 + de, e0)  # §3.14
    else:
        e = e0
    zen = 90.0 - e  # §3.14
    az = np.arctan2(-west, -south) * (1.0 / _DEG)  # astronomers' azimuth + 180, §3.15
    az += 360.0 * (az < 0.0)
    az -= 360.0 * (az >= 360.0)
    return zen, az
