"""The geomagnetic main field and the tilt-compensated magnetometer heading (docs/conventions.md:
NED, body FRD, ZYX Euler, yaw from north toward east).

The field comes from NOAA NCEI's own packages: the World Magnetic Model through
``wmm-calculator`` (WMM2025, valid from its release on 2024-11-13 to 2030-01-01) and, for earlier
times, IGRF-14 from the coefficient file that ships with its core library ``geomaglib``, evaluated
with that library's spherical-harmonic code. IGRF-14 is definitive (DGRF) up to 2020 and agrees
with the WMM to well within the WMM's own error (about 140 nT a component, 0.3 to 0.5 deg of
declination at mid latitudes), so a flight from 2017 gets the field as measured afterwards rather
than the WMM2015 forecast made before it.

Heights are taken above the WGS-84 ellipsoid. A GPS altitude above mean sea level differs from it
by the geoid undulation (within about 110 m), which changes the field by under 3 nT (the vertical
gradient is about 0.025 nT/m): far inside the models' error, so either may be passed.
"""

from __future__ import annotations

import functools
import importlib.resources
import warnings
from typing import NamedTuple

import numpy as np
from geomaglib import legendre, magmath, sh_loader, sh_vars, util
from numpy.typing import ArrayLike, NDArray
from wmm import wmm_calc

from polnav.checks import array
from polnav.errors import PolnavError
from polnav.parallel import map_chunks
from polnav.timeconv import to_iso_utc, to_posix_seconds

__all__ = ["POLE_MARGIN_DEG", "declination_rad", "mag_heading_along", "mag_heading_rad",
           "mag_heading_sigma_rad", "magnetic_field_ned"]

#: Latitudes closer than this to a geographic pole are refused: north, and so the declination,
#: is undefined there, and geomaglib's Legendre recursion breaks down within about 2e-4 deg.
POLE_MARGIN_DEG = 1e-3

_IGRF_FIRST_YEAR = 1900.0
_IGRF_END_YEAR = 2030.0
_IGRF_STEP_YEARS = 5.0
_IGRF_DEGREE = 13
_ALT_RANGE_M = (-1000.0, 600000.0)  # the height range the IGRF-14 coefficient file declares
_CHUNK = 20000  # samples per evaluation: geomaglib holds ~2 x 105 arrays of this length


class _Igrf(NamedTuple):
    epochs: NDArray[np.float64]  # (E,) decimal years
    g: NDArray[np.float64]  # (E, K) Gauss coefficients (nT), geomaglib's flat (n, m) order
    h: NDArray[np.float64]
    g_rate: NDArray[np.float64]  # (E, K) nT/year from each epoch to the next (the last: the SV)
    h_rate: NDArray[np.float64]


class _Wmm(NamedTuple):
    name: str  # as the coefficient file's header says, e.g. "WMM-2025"
    start_year: float  # its release date (the header's), decimal year
    end_year: float  # epoch + 5, exclusive


def magnetic_field_ned(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike, utc_s: ArrayLike) -> NDArray[np.float64]:
    """The main geomagnetic field in NED, microtesla, shape ``broadcast(inputs) + (3,)``.

    ``lat_deg`` geodetic, [-90, 90] (refused within :data:`POLE_MARGIN_DEG` of a pole);
    ``lon_deg`` east, any finite value; ``alt_m`` above the WGS-84 ellipsoid (see the module
    notes), [-1 km, 600 km]; ``utc_s`` POSIX seconds (or any time :func:`polnav.timeconv.
    to_posix_seconds` takes) from 1900-01-01 to 2030-01-01 (exclusive). WMM2025 where it is
    valid, IGRF-14 before it. Raises :class:`~polnav.errors.PolnavError` naming the argument.
    """
    lat, lon, alt, year, shape = _inputs(lat_deg, lon_deg, alt_m, utc_s)
    out = np.empty((lat.size, 3))
    wmm_span = _wmm()
    use_wmm = (year >= wmm_span.start_year) & (year < wmm_span.end_year)

    def work(i0: int, i1: int) -> None:
        part = out[i0:i1]
        sl = slice(i0, i1)
        for model, mask in ((_wmm_nt, use_wmm[sl]), (_igrf_nt, ~use_wmm[sl])):
            if mask.any():
                part[mask] = model(lat[sl][mask], lon[sl][mask], alt[sl][mask] / 1000.0, year[sl][mask])

    with warnings.catch_warnings():
        # their blackout-zone notices (mag_heading_sigma_rad says what a weak horizontal field
        # costs) and pole notices (_inputs refuses the poles)
        warnings.filterwarnings("ignore", category=UserWarning, module=r"(wmm|geomaglib)(\.|$)")
        map_chunks(work, lat.size, _CHUNK)
    return out.reshape(shape + (3,)) / 1000.0


def declination_rad(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike, utc_s: ArrayLike) -> NDArray[np.float64]:
    """Magnetic declination ``D = atan2(Y, X)`` (rad, east of true north positive, in (-pi, pi])
    of :func:`magnetic_field_ned` at the same arguments."""
    b = magnetic_field_ned(lat_deg, lon_deg, alt_m, utc_s)
    return np.arctan2(b[..., 1], b[..., 0])


def mag_heading_rad(field_body_ut: ArrayLike, roll_rad: ArrayLike, pitch_rad: ArrayLike,
                    declination_rad: ArrayLike = 0.0) -> NDArray[np.float64]:
    """True heading (ZYX yaw, from true north toward east, in (-pi, pi]) from magnetometer
    readings ``field_body_ut`` (..., 3) in body FRD and the vehicle's roll and pitch (rad).

    With ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)`` and the NED field ``[H cos D, H sin D, Z]``, the
    body field de-rotated by roll and pitch, ``m = Ry(pitch) Rx(roll) m_body``, is the NED
    field turned by ``-yaw`` about the vertical, so ``yaw = atan2(-m_y, m_x) + D``. Only the
    field's direction counts (any unit). ``roll_rad``, ``pitch_rad`` and ``declination_rad``
    broadcast against ``field_body_ut.shape[:-1]``. The heading is undefined where the field
    is vertical (``m_x = m_y = 0``); near pitch +-90 deg it is as ill-conditioned as the yaw.
    """
    m = _finite("field_body_ut", field_body_ut)
    if m.ndim == 0 or m.shape[-1] != 3:
        raise PolnavError(f"field_body_ut must have shape (..., 3), got {m.shape}")
    roll, pitch, dec = (_broadcast(name, _finite(name, v), m.shape[:-1]) for name, v in
                        (("roll_rad", roll_rad), ("pitch_rad", pitch_rad), ("declination_rad", declination_rad)))
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    mx, my, mz = m[..., 0], m[..., 1], m[..., 2]
    level_x = cp * mx + sp * (sr * my + cr * mz)
    level_y = cr * my - sr * mz
    heading = np.pi - np.mod(np.pi - (np.arctan2(-level_y, level_x) + dec), 2.0 * np.pi)
    # np.mod of a tiny negative is 2 pi in floating point: the one value that lands on -pi
    return np.where(heading <= -np.pi, heading + 2.0 * np.pi, heading)


def mag_heading_sigma_rad(field_noise_ut: ArrayLike, horizontal_field_ut: ArrayLike) -> NDArray[np.float64]:
    """1-sigma of :func:`mag_heading_rad` from magnetometer noise alone, to first order:
    ``sigma_heading = sigma_field / |B_horizontal|`` (rad).

    ``field_noise_ut`` is the noise's 1-sigma per axis (isotropic, microtesla), ``horizontal_field_ut``
    the local horizontal field strength ``hypot(X, Y)`` (from :func:`magnetic_field_ned`, or
    measured). Rotations keep isotropic noise isotropic, and only its horizontal part across the
    field turns the heading, by ``noise / |B_h|``; infinite where ``B_h = 0``. Not included: the
    roll and pitch errors, which tilt the vertical field into the horizontal plane (up to
    ``tan(inclination)`` times their error), uncorrected hard and soft iron, and the model's
    declination error (WMM2025: about ``sqrt(0.26^2 + (5417 nT / H)^2)`` deg).
    """
    noise = _finite("field_noise_ut", field_noise_ut)
    bh = _finite("horizontal_field_ut", horizontal_field_ut)
    if np.any(noise < 0) or np.any(bh < 0):
        raise PolnavError("field_noise_ut and horizontal_field_ut must be >= 0")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(bh > 0, noise / np.where(bh > 0, bh, 1.0), np.inf)


def mag_heading_along(t_mag_s: ArrayLike, field_body_ut: ArrayLike, t_att_s: ArrayLike, roll_rad: ArrayLike,
                      pitch_rad: ArrayLike, declination_rad: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`mag_heading_rad` at each magnetometer time, with the attitude's roll and pitch
    interpolated to it: returns ``(t, heading_rad)`` for the samples of ``t_mag_s`` inside
    ``[t_att_s[0], t_att_s[-1]]`` (the others are left out), in their order.

    ``t_mag_s`` (N,) and ``field_body_ut`` (N, 3) body FRD; ``t_att_s`` (M,) strictly increasing
    with ``roll_rad``, ``pitch_rad`` (M,); ``declination_rad`` a number or (N,). Roll is
    unwrapped before the linear interpolation, so a roll through +-pi does not swing through 0
    (pitch stays within +-pi/2). The field is taken as given: a log's magnetometer carries
    whatever hard-iron, soft-iron and motor-current errors the autopilot's calibration left (all
    of them in raw messages), and nothing here corrects them.
    """
    t_mag = _finite("t_mag_s", t_mag_s)
    t_att = _finite("t_att_s", t_att_s)
    field = _finite("field_body_ut", field_body_ut)
    if t_mag.ndim != 1 or field.shape != t_mag.shape + (3,):
        raise PolnavError(f"t_mag_s must be (N,) and field_body_ut (N, 3), got {t_mag.shape} and {field.shape}")
    roll = _finite("roll_rad", roll_rad)
    pitch = _finite("pitch_rad", pitch_rad)
    if t_att.ndim != 1 or t_att.size < 2 or roll.shape != t_att.shape or pitch.shape != t_att.shape:
        raise PolnavError(f"t_att_s, roll_rad and pitch_rad must be (M,) with M >= 2, got {t_att.shape}, "
                          f"{roll.shape} and {pitch.shape}")
    if np.any(np.diff(t_att) <= 0):
        raise PolnavError("t_att_s must be strictly increasing")
    dec = _broadcast("declination_rad", _finite("declination_rad", declination_rad), t_mag.shape)
    keep = (t_mag >= t_att[0]) & (t_mag <= t_att[-1])
    t = t_mag[keep]
    roll_at = np.interp(t, t_att, np.unwrap(roll))
    pitch_at = np.interp(t, t_att, pitch)
    return t, mag_heading_rad(field[keep], roll_at, pitch_at, dec[keep])


def _inputs(lat_deg, lon_deg, alt_m, utc_s) -> tuple[NDArray, NDArray, NDArray, NDArray, tuple[int, ...]]:
    """Checked, broadcast and flattened (lat, lon in [-180, 180), alt, decimal year) and the shape."""
    lat = _finite("lat_deg", lat_deg)
    if np.any(np.abs(lat) > 90.0):
        raise PolnavError(f"lat_deg = {lat[np.abs(lat) > 90.0].flat[0]} is outside [-90, 90] (degrees north)")
    if np.any(np.abs(lat) > 90.0 - POLE_MARGIN_DEG):
        raise PolnavError(f"lat_deg = {lat[np.abs(lat) > 90.0 - POLE_MARGIN_DEG].flat[0]} is within "
                          f"{POLE_MARGIN_DEG} deg of a geographic pole, where north and the declination are undefined")
    lon = _finite("lon_deg", lon_deg)
    alt = _finite("alt_m", alt_m)
    lo, hi = _ALT_RANGE_M
    if np.any((alt < lo) | (alt > hi)):
        raise PolnavError(f"alt_m = {alt[(alt < lo) | (alt > hi)].flat[0]} is outside [{lo:g}, {hi:g}] "
                          "(metres above the WGS-84 ellipsoid)")
    t = to_posix_seconds(utc_s)
    year = _decimal_year(t)
    wmm_span = _wmm()
    end = max(_IGRF_END_YEAR, wmm_span.end_year)
    bad = (year < _IGRF_FIRST_YEAR) | (year >= end)
    if np.any(bad):
        raise PolnavError(f"utc_s = {to_iso_utc(t[bad].flat[0])} is outside the geomagnetic models: IGRF-14 from "
                          f"{_date_of_year(_IGRF_FIRST_YEAR)}, {wmm_span.name} from {_date_of_year(wmm_span.start_year)} "
                          f"to {_date_of_year(end)} (exclusive)")
    try:
        shape = np.broadcast_shapes(lat.shape, lon.shape, alt.shape, t.shape)
    except ValueError:
        raise PolnavError(f"argument shapes do not broadcast together: lat_deg {lat.shape}, lon_deg {lon.shape}, "
                          f"alt_m {alt.shape}, utc_s {t.shape}") from None
    flat = [np.broadcast_to(a, shape).reshape(-1) for a in (lat, (lon + 180.0) % 360.0 - 180.0, alt, year)]
    return (*flat, shape)


def _finite(name: str, value: ArrayLike) -> NDArray[np.float64]:
    a = array(value, name)
    if not np.all(np.isfinite(a)):
        raise PolnavError(f"{name} must be finite, got {a[~np.isfinite(a)].flat[0]}")
    return a


def _broadcast(name: str, a: NDArray, shape: tuple[int, ...]) -> NDArray[np.float64]:
    try:
        return np.broadcast_to(a, shape)
    except ValueError:
        raise PolnavError(f"{name} of shape {a.shape} does not broadcast to {shape}") from None


def _decimal_year(posix_s: NDArray) -> NDArray[np.float64]:
    """Year plus the elapsed fraction of it (UTC), as the WMM and IGRF take time."""
    seconds = np.floor(posix_s).astype(np.int64).astype("datetime64[s]")
    year = seconds.astype("datetime64[Y]")
    start = year.astype("datetime64[s]").astype(np.int64)
    length = (year + 1).astype("datetime64[s]").astype(np.int64) - start
    return 1970.0 + year.astype(np.int64) + (posix_s - start) / length


def _date_of_year(year: float) -> str:
    """ISO date (UTC) of a decimal year, to the nearest second: the inverse of _decimal_year."""
    whole = int(np.floor(year))
    start, end = (np.datetime64(f"{y:04d}-01-01", "s").astype(np.int64) for y in (whole, whole + 1))
    return to_iso_utc(round(float(start + (year - whole) * (end - start))))[:10]


@functools.cache
def _wmm() -> _Wmm:
    """The validity of the WMM that ``wmm-calculator`` ships, read from its coefficient file."""
    coefs = wmm_calc().load_coeffs()
    return _Wmm(str(coefs["model_name"]), float(np.asarray(coefs["min_year"]).reshape(-1)[0]),
                float(coefs["epoch"]) + 5.0)


def _wmm_nt(lat: NDArray, lon: NDArray, alt_km: NDArray, year: NDArray) -> NDArray[np.float64]:
    """NED field (nT) of the WMM through ``wmm-calculator``'s documented calls."""
    model = wmm_calc()
    model.setup_time(dyear=year)
    model.setup_env(lat, lon, alt_km)
    b = model.get_all()
    return np.stack([b["x"], b["y"], b["z"]], axis=-1)


@functools.cache
def _igrf() -> _Igrf:
    """IGRF-14's 5-yearly coefficients from geomaglib's file, degree 10 before 2000 padded with
    zeros to 13 (so, as in the IAGA's own code, degrees 11-13 grow from 0 over 1995-2000)."""
    epochs = np.arange(_IGRF_FIRST_YEAR, _IGRF_END_YEAR, _IGRF_STEP_YEARS)
    size = sh_loader.calc_sh_degrees_to_num_elems(_IGRF_DEGREE)
    g, h = np.zeros((epochs.size, size)), np.zeros((epochs.size, size))
    with importlib.resources.as_file(importlib.resources.files("geomaglib") / "cof" / "IGRF14_sv.COF") as path:
        for i, epoch in enumerate(epochs):
            coefs, _ = sh_loader.load_igrf_coef(str(path), skip_two_columns=True, load_year=int(epoch))
            n = len(coefs["g"])
            g[i, :n], h[i, :n] = coefs["g"], coefs["h"]
    g_sv, h_sv = np.zeros(size), np.zeros(size)
    g_sv[:n], h_sv[:n] = coefs["g_sv"], coefs["h_sv"]  # the last epoch's predicted secular variation
    g_rate = np.vstack([np.diff(g, axis=0) / _IGRF_STEP_YEARS, g_sv])
    h_rate = np.vstack([np.diff(h, axis=0) / _IGRF_STEP_YEARS, h_sv])
    return _Igrf(epochs, g, h, g_rate, h_rate)


def _igrf_nt(lat: NDArray, lon: NDArray, alt_km: NDArray, year: NDArray) -> NDArray[np.float64]:
    """NED field (nT) of IGRF-14: coefficients linear in time between the 5-yearly epochs (the
    IGRF's definition), summed by geomaglib (Langel's recursion, geodetic rotation)."""
    c = _igrf()
    k = np.minimum(((year - _IGRF_FIRST_YEAR) // _IGRF_STEP_YEARS).astype(np.int64), c.epochs.size - 1)
    dt = (year - c.epochs[k])[:, None]
    g = (c.g[k] + dt * c.g_rate[k]).T  # (K, N): geomaglib indexes the coefficient first
    h = (c.h[k] + dt * c.h_rate[k]).T
    r_km, geocentric_lat = util.geod_to_geoc_lat(lat, alt_km)
    sph = sh_vars.comp_sh_vars(lon, r_km, geocentric_lat, _IGRF_DEGREE)
    leg = legendre.Flattened_Chaos_Legendre1(_IGRF_DEGREE, 90.0 - geocentric_lat, silence_warnings=True)
    b_theta, b_phi, b_r = magmath.mag_SPH_summation(_IGRF_DEGREE, sph, g, h, leg, geocentric_lat)
    return np.stack(magmath.rotate_magvec(b_theta, b_phi, b_r, geocentric_lat, lat), axis=-1)
