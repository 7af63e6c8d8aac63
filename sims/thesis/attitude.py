"""Algorithms 5.9 to 5.13 (reconstructed): yaw from the meridian azimuth or from the pattern,
and roll/pitch/yaw from the pattern by bounded minimization. See :mod:`sims.thesis`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from polnav.camera.inverse import StokesImage
from polnav.errors import PolnavError
from polnav.geometry import check_rotation, direction_ned, euler_zyx_to_matrix, matrix_to_euler_zyx, rotate_about_axis, wrap_axial
from polnav.sky.rayleigh import thesis_aop
from sims.thesis.alpha import (
    CONTOUR_TOL_DEG,
    MAX_RMS_RESIDUAL_DEG,
    MIN_PATTERN_PIXELS,
    PATTERN_MIN_DOP,
    alpha_world,
    bounded_multistart,
    captured_alpha,
    check_image,
    contour_mask,
    rotate_vectors,
)
from sims.thesis.sun import solar_azimuth_from_meridian

__all__ = ["AttitudeFix", "GRID_PIXELS", "YawFix", "attitude_from_pattern", "yaw_from_azimuth", "yaw_from_pattern"]


#: 5.12 / 5.13: the grid of starts is evaluated on at most about this many pixels (our choice).
GRID_PIXELS = 2000


@dataclass(frozen=True)
class YawFix:
    """Algorithms 5.9 to 5.11: the vehicle's yaw (radians, [0, 2 pi), from north toward east),
    the cost at the minimum (rad^2; for 5.9 the meridian fit's RMS distance squared), the RMS
    alpha residual (radians, NaN for 5.9), pixels used. ``valid`` False with a ``reason``."""

    valid: bool
    yaw_rad: float = float("nan")
    cost: float = float("nan")
    rms_residual_rad: float = float("nan")
    n_pixels: int = 0
    reason: str | None = None

    @property
    def yaw_deg(self) -> float:
        return float(np.rad2deg(self.yaw_rad))


@dataclass(frozen=True)
class AttitudeFix:
    """Algorithms 5.12 / 5.13: ZYX Euler ``roll, pitch, yaw`` (radians; ``R_nb = Rz Ry Rx``),
    cost (rad^2), RMS alpha residual (radians), pixels used, ``valid`` / ``reason``;
    ``sun_body`` the ephemeris sun in the body frame (FRD) at that attitude, the part of it the
    pattern determines; ``tie_broken`` True when all three angles were free and the rotation
    about the sun axis (unobservable, see :func:`attitude_from_pattern`) was fixed by the
    closest-to-the-bounds'-centre rule."""

    valid: bool
    roll_rad: float = float("nan")
    pitch_rad: float = float("nan")
    yaw_rad: float = float("nan")
    cost: float = float("nan")
    rms_residual_rad: float = float("nan")
    n_pixels: int = 0
    reason: str | None = None
    sun_body: NDArray[np.float64] | None = None
    tie_broken: bool = False

    @property
    def euler_deg(self) -> NDArray[np.float64]:
        """``[roll, pitch, yaw]`` in degrees."""
        return np.rad2deg([self.roll_rad, self.pitch_rad, self.yaw_rad])


def yaw_from_azimuth(img: StokesImage, R_body_camera: ArrayLike, sun_azimuth_ned_rad: float,
                     roll_rad: float = 0.0, pitch_rad: float = 0.0, **meridian_kwargs) -> YawFix:
    """Algorithm 5.9 (reconstructed): ground-vehicle yaw from the solar azimuth. 5.6 measures
    the sun's azimuth in the vehicle's level frame (the rays levelled by the known ``roll_rad``
    and ``pitch_rad``: ``R_level_camera = Ry(pitch) Rx(roll) R_body_camera``, 0 for a level
    vehicle); the yaw is the ephemeris azimuth ``sun_azimuth_ned_rad`` (from north) minus it,
    in [0, 2 pi). ``cost`` is the meridian fit's mean squared distance (rad^2)."""
    R_level = euler_zyx_to_matrix(roll_rad, pitch_rad, 0.0) @ check_rotation(R_body_camera, "R_body_camera")
    m = solar_azimuth_from_meridian(img, R_level, **meridian_kwargs)
    if not m.valid:
        return YawFix(False, n_pixels=m.n_pixels, reason=m.reason)
    yaw = float(np.mod(sun_azimuth_ned_rad - m.sun_azimuth_rad, 2 * np.pi))
    return YawFix(True, yaw, m.rms_distance_rad ** 2, float("nan"), m.n_inliers)


def _pattern_samples(img: StokesImage, R_body_camera: NDArray, pixels: str, min_dop: float, tol_deg: float,
                     R_guess_nb: NDArray) -> tuple[NDArray, NDArray]:
    """Camera-frame E-vectors and rays of the pixels a pattern minimization uses: DoP above
    ``min_dop`` (``"dop"``), or the +-45 deg contours of the alpha seen at the attitude
    ``R_guess_nb`` (``"contours"``: the mask is picked once, at the centre of the bounds)."""
    if pixels == "dop":
        dop = img.dop
        mask = np.asarray(img.valid, bool) & np.isfinite(dop) & (np.nan_to_num(dop) > min_dop)
    elif pixels == "contours":
        cap = captured_alpha(img, R_guess_nb @ R_body_camera, max_zenith_deg=180.0)
        mask = contour_mask(cap, tol_deg)
    else:
        raise PolnavError(f"pixels must be 'dop' or 'contours', got {pixels!r}")
    mask &= np.isfinite(img.rays[..., 0])
    idx = np.flatnonzero(mask.ravel())
    sub = img.take(idx)
    return sub.e_vectors(), sub.rays


def _pattern_cost(e_cam: NDArray, d_cam: NDArray, R_body_camera: NDArray, sun_zenith_rad: float,
                  sun_azimuth_rad: float):
    """``f(roll, pitch, yaw)`` = ``sum wrap(model alpha - captured alpha)^2`` with the rays and
    E-vectors taken to NED by the candidate attitude."""
    def f(roll: float, pitch: float, yaw: float) -> float:
        R_nc = euler_zyx_to_matrix(roll, pitch, yaw) @ R_body_camera
        alpha, z, a = alpha_world(rotate_vectors(R_nc, e_cam), rotate_vectors(R_nc, d_cam))
        return float(np.sum(wrap_axial(thesis_aop(z, a, sun_zenith_rad, sun_azimuth_rad) - alpha) ** 2))
    return f


def yaw_from_pattern(img: StokesImage, R_body_camera: ArrayLike, sun_zenith_rad: float, sun_azimuth_ned_rad: float,
                     yaw_bounds_deg: tuple[float, float] = (0.0, 360.0), *, roll_rad: float = 0.0,
                     pitch_rad: float = 0.0, pixels: str = "dop", min_dop: float = PATTERN_MIN_DOP,
                     tol_deg: float = CONTOUR_TOL_DEG, n_starts: int | None = None) -> YawFix:
    """Algorithms 5.10 (``pixels="contours"``, the +-45 deg contours) and 5.11
    (``pixels="dop"``, DoP > 0.4), reconstructed: the yaw that best turns the captured pattern
    onto the model (thesis eq. 3.2 with the ephemeris sun ``sun_zenith_rad``,
    ``sun_azimuth_ned_rad``), by bounded scalar minimization over ``yaw_bounds_deg`` of
    ``sum wrap(model alpha - captured alpha)^2``, the captured alpha taken with the rays and
    E-vectors rotated by ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)`` (roll and pitch known, 0 for a
    level vehicle). Multi-start: ``n_starts`` sub-intervals (default one per 60 deg of the
    bounds, at least 3; our choice)."""
    check_image(img)
    R_bc = check_rotation(R_body_camera, "R_body_camera")
    lo, hi = float(yaw_bounds_deg[0]), float(yaw_bounds_deg[1])
    if not hi >= lo:
        raise PolnavError(f"yaw_bounds_deg must be (low, high) with low <= high, got {yaw_bounds_deg}")
    guess = euler_zyx_to_matrix(roll_rad, pitch_rad, np.deg2rad(0.5 * (lo + hi)))
    e, d = _pattern_samples(img, R_bc, pixels, min_dop, tol_deg, guess)
    n = len(e)
    if n < MIN_PATTERN_PIXELS:
        return YawFix(False, n_pixels=n, reason=f"too few pattern pixels: {n} < {MIN_PATTERN_PIXELS}")
    f = _pattern_cost(e, d, R_bc, float(sun_zenith_rad), float(sun_azimuth_ned_rad))
    k = n_starts if n_starts is not None else max(3, int(np.ceil((hi - lo) / 60.0)))
    y, c = bounded_multistart(lambda y: f(roll_rad, pitch_rad, y), np.deg2rad(lo), np.deg2rad(hi), k)
    rms = float(np.sqrt(c / n))
    if rms > np.deg2rad(MAX_RMS_RESIDUAL_DEG):
        return YawFix(False, float(np.mod(y, 2 * np.pi)), c, rms, n,
                      reason=f"the model does not fit: RMS alpha residual {np.rad2deg(rms):.1f} deg")
    return YawFix(True, float(np.mod(y, 2 * np.pi)), c, rms, n)


def attitude_from_pattern(img: StokesImage, R_body_camera: ArrayLike, sun_zenith_rad: float,
                          sun_azimuth_ned_rad: float, bounds_deg: ArrayLike, *, pixels: str = "dop",
                          min_dop: float = PATTERN_MIN_DOP, tol_deg: float = CONTOUR_TOL_DEG,
                          n_starts: int = 3, grid_step_deg: tuple[float, float, float] = (5.0, 5.0, 15.0),
                          method: str = "Powell", tie_break: bool = True) -> AttitudeFix:
    """Algorithms 5.12 / 5.13 (reconstructed): roll, pitch and yaw by bounded minimization of
    ``sum wrap(model alpha - captured alpha)^2`` with the captured rays and E-vectors rotated
    by the candidate attitude (thesis eq. 3.2 model with the ephemeris sun).

    ``bounds_deg`` ``[[roll_lo, roll_hi], [pitch_lo, pitch_hi], [yaw_lo, yaw_hi]]`` (ZYX Euler,
    degrees) from the caller; an angle whose bounds are equal is held there (5.12: two angles
    free, e.g. roll and yaw with pitch pinned; 5.13: all three). ``scipy.optimize.minimize``
    with ``method`` ``"Powell"`` (default) or ``"L-BFGS-B"`` and those bounds, as MATLAB's
    ``fminsearchbnd``.

    **Degeneracy** (found while reproducing, not in the description): the residual at a pixel
    is the angle between the rotated measured E-vector ``R E_c`` and the model ``s x R d_c``,
    which depends on the attitude only through the sun in the camera frame ``R^T s``. Turning
    the attitude about the sun axis (``R -> Rot(s, t) R``) leaves the cost unchanged: the AoP
    pattern (and the Rayleigh DoP) fix two of the three angles. With pitch (or any angle)
    pinned, as 5.12, the attitude is determined; with all three free (5.13) the minimizer stops
    anywhere on a one-parameter family within the bounds. Our tie-break (``tie_break=True``):
    the point of that family (within the bounds) closest to the centre of the bounds, in
    angles scaled by the bounds' half-widths; ``sun_body`` is what the pattern measures.

    Multi-start (our choice): the cost is first evaluated on a grid over the bounds (steps of
    at most ``grid_step_deg`` for roll, pitch, yaw; on at most :data:`GRID_PIXELS` of the DoP
    pixels), and the minimizer is started from the ``n_starts`` best grid points, the lowest
    result kept. ``pixels``: ``"dop"`` (DoP > ``min_dop``) or ``"contours"`` (the +-45 deg
    contours of the alpha seen at the best grid point)."""
    check_image(img)
    R_bc = check_rotation(R_body_camera, "R_body_camera")
    b = np.asarray(bounds_deg, float)
    if b.shape != (3, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] < b[:, 0]):
        raise PolnavError(f"bounds_deg must be [[lo, hi]] * 3 (roll, pitch, yaw) with lo <= hi, got {b.tolist()}")
    if method not in ("Nelder-Mead", "Powell", "L-BFGS-B"):
        raise PolnavError(f"method must be 'Nelder-Mead', 'Powell' or 'L-BFGS-B', got {method!r}")
    br = np.deg2rad(b)
    centre = br.mean(1)
    zs, as_ = float(sun_zenith_rad), float(sun_azimuth_ned_rad)
    e, d = _pattern_samples(img, R_bc, "dop", min_dop, tol_deg, np.eye(3))
    if len(e) < MIN_PATTERN_PIXELS:
        return AttitudeFix(False, n_pixels=len(e), reason=f"too few pattern pixels: {len(e)} < {MIN_PATTERN_PIXELS}")
    free = br[:, 1] > br[:, 0]
    # the grid of starts
    axes = []
    for (lo, hi), st in zip(br, grid_step_deg):  # cell centres, off the bounds
        k = max(1, int(np.ceil((hi - lo) / np.deg2rad(st))))
        axes.append(lo + (np.arange(k) + 0.5) * (hi - lo) / k)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    step = max(1, len(e) // GRID_PIXELS)
    g = _pattern_cost(e[::step], d[::step], R_bc, zs, as_)
    gc = np.array([g(*x) for x in grid])
    starts = grid[np.argsort(gc)[:max(1, int(n_starts))]]
    if pixels == "contours":
        e, d = _pattern_samples(img, R_bc, "contours", min_dop, tol_deg, euler_zyx_to_matrix(*starts[0]))
    elif pixels != "dop":
        raise PolnavError(f"pixels must be 'dop' or 'contours', got {pixels!r}")
    n = len(e)
    if n < MIN_PATTERN_PIXELS:
        return AttitudeFix(False, n_pixels=n, reason=f"too few pattern pixels: {n} < {MIN_PATTERN_PIXELS}")
    f = _pattern_cost(e, d, R_bc, zs, as_)

    def full(x: NDArray) -> NDArray:
        v = centre.copy()
        v[free] = x
        return v

    best_x, best_c = starts[0], f(*starts[0])
    if free.any():
        for x0 in starts:
            opts = {"Powell": {"xtol": 1e-7, "ftol": 1e-12, "direc": np.diag(0.25 * (br[free, 1] - br[free, 0]))},
                    "L-BFGS-B": {"ftol": 1e-14, "gtol": 1e-10},
                    "Nelder-Mead": {"xatol": 1e-7, "fatol": 1e-12, "maxfev": 2000}}[method]
            res = minimize(lambda x: f(*full(x)), x0[free], method=method, bounds=[tuple(r) for r in br[free]],
                           options=opts)
            if res.fun < best_c:
                best_x, best_c = full(res.x), float(res.fun)
    rms = float(np.sqrt(best_c / n))
    s_ned = direction_ned(zs, as_)
    broken = bool(tie_break and free.all())
    if broken:
        best_x = _closest_on_sun_circle(best_x, s_ned, br)
    r, p, y = (float(v) for v in best_x)
    sun_body = euler_zyx_to_matrix(r, p, y).T @ s_ned
    y = float(np.mod(y, 2 * np.pi))
    if rms > np.deg2rad(MAX_RMS_RESIDUAL_DEG):
        return AttitudeFix(False, r, p, y, best_c, rms, n,
                           reason=f"the model does not fit: RMS alpha residual {np.rad2deg(rms):.1f} deg",
                           sun_body=sun_body, tie_broken=broken)
    return AttitudeFix(True, r, p, y, best_c, rms, n, sun_body=sun_body, tie_broken=broken)


def _closest_on_sun_circle(x_rad: NDArray, s_ned: NDArray, bounds_rad: NDArray) -> NDArray:
    """The attitude ``Rot(s, t) R_nb(x)`` (same sun in the body, same cost) whose ZYX angles
    are closest to the centre of the bounds (differences scaled by the half-widths, angles
    wrapped), within the bounds; ``x`` itself if no turn keeps it within them."""
    centre = bounds_rad.mean(1)
    half = np.maximum(0.5 * (bounds_rad[:, 1] - bounds_rad[:, 0]), 1e-9)
    R0 = euler_zyx_to_matrix(*x_rad)

    def angles(t: NDArray) -> NDArray:
        Rt = rotate_about_axis(np.swapaxes(np.broadcast_to(R0, np.shape(t) + (3, 3)), -1, -2), s_ned,
                               np.asarray(t)[..., None])
        return np.stack(matrix_to_euler_zyx(np.swapaxes(Rt, -1, -2)), -1)

    def inside(v: NDArray) -> NDArray:
        dv = np.abs(np.mod(v - centre + np.pi, 2 * np.pi) - np.pi)
        return np.all(dv <= half + 1e-9, -1)

    def score(t):
        v = angles(t)
        dv = (np.mod(v - centre + np.pi, 2 * np.pi) - np.pi) / half
        return np.sum(dv * dv, -1) + np.where(inside(v), 0.0, 1e6)

    ts = np.linspace(-np.pi, np.pi, 721)
    k = int(np.argmin(score(ts)))
    res = minimize_scalar(lambda t: float(score(np.array(t))), bounds=(ts[max(k - 1, 0)], ts[min(k + 1, 720)]),
                          method="bounded", options={"xatol": 1e-10})
    v = angles(np.array(res.x))
    if not inside(v):
        return np.asarray(x_rad, float)
    v[2] = centre[2] + np.mod(v[2] - centre[2] + np.pi, 2 * np.pi) - np.pi  # yaw on the bounds' branch
    return v
