"""Algorithms 5.6 to 5.8 (reconstructed): the solar azimuth from the solar-antisolar meridian
and the solar zenith angle from the +-45 deg contours or the DoP > 0.4 pattern. See
:mod:`sims.thesis`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.inverse import StokesImage
from polnav.geometry import wrap_axial
from polnav.sky.rayleigh import thesis_aop
from sims.thesis.alpha import (
    CONTOUR_TOL_DEG,
    MAX_RMS_RESIDUAL_DEG,
    MIN_PATTERN_PIXELS,
    N_STARTS,
    PATTERN_MIN_DOP,
    CapturedAlpha,
    bounded_multistart,
    captured_alpha,
    contour_mask,
    thesis_azimuth_deg,
)

__all__ = ["MERIDIAN_ALPHA_DEG", "MIN_CORRELATION", "MIN_MERIDIAN_PIXELS", "MIN_SIDE_DOP_DIFFERENCE", "MeridianFix", "RANSAC_HYPOTHESES", "RANSAC_REFINE", "RANSAC_SCORE_POINTS", "RANSAC_THRESHOLD_RAD", "ZenithFix", "solar_azimuth_from_meridian", "solar_zenith_from_contours", "solar_zenith_from_pattern"]


#: 5.6: a pixel is on the meridian when ``|alpha|`` is below this (our choice of value).
MERIDIAN_ALPHA_DEG = 2.0
#: 5.6: at least this many meridian pixels for a fix (our choice).
MIN_MERIDIAN_PIXELS = 20
#: 5.6: the least-squares line when ``|corrcoef(x, y)|`` is at least this, else RANSAC (our choice).
MIN_CORRELATION = 0.9
#: 5.6 RANSAC: hypotheses (pairs of points), inlier distance in the equidistant plane
#: (radians of zenith angle), refinement passes (our choices).
RANSAC_HYPOTHESES = 256
RANSAC_THRESHOLD_RAD = np.deg2rad(8.0)
RANSAC_REFINE = 3
#: 5.6 RANSAC: hypotheses are scored on at most about this many of the points (a regular
#: stride), the refinement uses them all (our choice).
RANSAC_SCORE_POINTS = 4000
#: 5.6: the two half-meridians' mean DoP must differ by at least this to choose the sun side.
MIN_SIDE_DOP_DIFFERENCE = 0.02


@dataclass(frozen=True)
class MeridianFix:
    """Algorithm 5.6. ``sun_azimuth_rad`` in [0, 2 pi), from the level frame's x (north) toward
    its y (east); ``method`` ``"lstsq"`` or ``"ransac"``; ``correlation`` the x-y correlation
    coefficient of the meridian pixels; ``slope`` of the fitted line ``y = slope x`` in the
    equidistant plane (x north, y east); ``n_pixels`` meridian pixels, ``n_inliers`` on the
    fitted line; ``side_dop`` the mean DoP of the solar and antisolar half-meridians;
    ``rms_distance_rad`` the inliers' RMS distance to the line. ``valid`` False with a
    ``reason`` when there is no fix."""

    valid: bool
    sun_azimuth_rad: float = float("nan")
    method: str | None = None
    correlation: float = float("nan")
    slope: float = float("nan")
    n_pixels: int = 0
    n_inliers: int = 0
    side_dop: tuple[float, float] = (float("nan"), float("nan"))
    rms_distance_rad: float = float("nan")
    reason: str | None = None

    @property
    def sun_azimuth_deg(self) -> float:
        """From north toward east, [0, 360)."""
        return float(np.rad2deg(self.sun_azimuth_rad))

    @property
    def sun_azimuth_thesis_deg(self) -> float:
        """The thesis' "from east to north" value, ``azimuth_from_north - 90`` (docs/conventions.md)."""
        return float(thesis_azimuth_deg(self.sun_azimuth_deg))


@dataclass(frozen=True)
class ZenithFix:
    """Algorithms 5.7 / 5.8: the sun's zenith angle (radians, [0, pi/2]) given the azimuth
    used (radians from north), the cost ``sum wrap(model - captured)^2`` (rad^2) at the
    minimum, its per-pixel RMS (radians) and the number of pixels. ``valid`` False with a
    ``reason`` when there is no fix."""

    valid: bool
    sun_zenith_rad: float = float("nan")
    sun_azimuth_rad: float = float("nan")
    cost: float = float("nan")
    rms_residual_rad: float = float("nan")
    n_pixels: int = 0
    reason: str | None = None

    @property
    def sun_zenith_deg(self) -> float:
        return float(np.rad2deg(self.sun_zenith_rad))


def _tls_line(p: NDArray) -> tuple[NDArray, NDArray]:
    """Orthogonal least-squares line through points ``(n, 2)``: centroid and unit direction."""
    c = p.mean(0)
    q = p - c
    _w, v = np.linalg.eigh(q.T @ q)
    return c, v[:, 1]


def _line_distance(p: NDArray, c: NDArray, u: NDArray) -> NDArray:
    return np.abs((p[..., 0] - c[0]) * u[1] - (p[..., 1] - c[1]) * u[0])


def _ransac_line(p: NDArray, threshold: float, rng: np.random.Generator) -> tuple[NDArray, NDArray, NDArray]:
    """Vectorized RANSAC: ``RANSAC_HYPOTHESES`` lines through random point pairs, the one with
    the most points within ``threshold`` (counted on at most ``RANSAC_SCORE_POINTS``), then
    ``RANSAC_REFINE`` passes of the orthogonal fit on its inliers. Returns centroid, direction,
    inlier mask."""
    n = len(p)
    i = rng.integers(0, n, RANSAC_HYPOTHESES)
    j = (i + rng.integers(1, n, RANSAC_HYPOTHESES)) % n
    d = p[j] - p[i]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    # distance of every (scoring) point to every hypothesis, (H, m)
    q = p[::max(1, n // RANSAC_SCORE_POINTS)]
    dist = np.abs((q[None, :, 0] - p[i, None, 0]) * d[:, None, 1] - (q[None, :, 1] - p[i, None, 1]) * d[:, None, 0])
    k = int(np.argmax((dist < threshold).sum(1)))
    c, u = p[i[k]], d[k]
    inl = _line_distance(p, c, u) < threshold
    for _ in range(RANSAC_REFINE):
        if inl.sum() < 2:
            break
        c, u = _tls_line(p[inl])
        inl = _line_distance(p, c, u) < threshold
    return c, u, inl


def _azimuth_from_slope(slope: float, x_sign: float, y_sign: float) -> float:
    """The slope-to-azimuth rule (reconstructed): the line ``y = slope x`` through the zenith
    point (x north, y east) and the side of it the sun is on (signs of the sun side's x and
    y). ``atan(slope)`` on the x > 0 side, ``+ 180 deg`` on the x < 0 side; a vertical line
    (x = 0) gives +-90 deg by the y side. Radians in [0, 2 pi)."""
    if x_sign > 0:
        a = np.arctan(slope)
    elif x_sign < 0:
        a = np.arctan(slope) + np.pi
    else:
        a = np.pi / 2 if y_sign >= 0 else -np.pi / 2
    return float(np.mod(a, 2 * np.pi))


def solar_azimuth_from_meridian(img: StokesImage, R_ned_camera: ArrayLike, *,
                                alpha_threshold_deg: float = MERIDIAN_ALPHA_DEG,
                                min_correlation: float = MIN_CORRELATION,
                                ransac_threshold_rad: float = RANSAC_THRESHOLD_RAD,
                                max_zenith_deg: float = 89.0, seed: int = 0,
                                captured: CapturedAlpha | None = None) -> MeridianFix:
    """Algorithm 5.6 (reconstructed): the solar azimuth from the solar-antisolar meridian.

    1. Meridian pixels: usable samples with ``|alpha| < alpha_threshold_deg``.
    2. Their points in the equidistant zenith plane ``(x, y) = z (cos a, sin a)`` (x north, y
       east of the level frame ``R_ned_camera`` maps the camera to). If
       ``|corrcoef(x, y)| >= min_correlation`` a least-squares line (orthogonal regression:
       our choice, well-posed for steep lines too), else RANSAC (vectorized, fixed ``seed``,
       inlier distance ``ransac_threshold_rad``, refined by orthogonal regression on the
       inliers). The thesis' criterion, reproduced as described, sends a meridian along an
       axis (x and y uncorrelated though collinear) to RANSAC, which then finds the same line.
    3. The side: the fitted line's inliers split by the zenith point into two half-meridians;
       the one of higher mean DoP is antisolar (it holds the DoP maximum, 90 deg from the sun),
       the sun is on the other. No fix when the two means differ by less than
       ``MIN_SIDE_DOP_DIFFERENCE`` or a half is empty.
    4. Slope-to-azimuth rules (:func:`_azimuth_from_slope`).

    ``captured``: a precomputed :func:`captured_alpha` of the same image and mounting.
    """
    cap = captured_alpha(img, R_ned_camera, max_zenith_deg) if captured is None else captured
    on = cap.usable & (np.abs(np.nan_to_num(cap.alpha_rad, nan=np.pi)) < np.deg2rad(alpha_threshold_deg))
    n = int(on.sum())
    if n < MIN_MERIDIAN_PIXELS:
        return MeridianFix(False, n_pixels=n, reason=f"too few meridian pixels: {n} < {MIN_MERIDIAN_PIXELS}")
    z, a, dop = cap.zenith_rad[on], cap.azimuth_rad[on], cap.dop[on]
    p = np.stack([z * np.cos(a), z * np.sin(a)], -1)
    sx, sy = p.std(0)
    r = float(np.corrcoef(p[:, 0], p[:, 1])[0, 1]) if sx > 0 and sy > 0 else 0.0
    if abs(r) >= min_correlation:
        method, (c, u) = "lstsq", _tls_line(p)
        inl = np.ones(n, bool)
    else:
        method = "ransac"
        c, u, inl = _ransac_line(p, ransac_threshold_rad, np.random.default_rng(seed))
    n_in = int(inl.sum())
    if n_in < MIN_MERIDIAN_PIXELS:
        return MeridianFix(False, method=method, correlation=r, n_pixels=n, n_inliers=n_in,
                           reason=f"too few pixels on the fitted meridian: {n_in} < {MIN_MERIDIAN_PIXELS}")
    rms = float(np.sqrt(np.mean(_line_distance(p[inl], c, u) ** 2)))
    t = p[inl] @ u  # position along the line, 0 at the foot of the zenith point
    pos, neg = t > 0, t < 0
    if not pos.any() or not neg.any():
        return MeridianFix(False, method=method, correlation=r, n_pixels=n, n_inliers=n_in, rms_distance_rad=rms,
                           reason="the meridian pixels are all on one side of the zenith: no sun side")
    dop_pos, dop_neg = float(dop[inl][pos].mean()), float(dop[inl][neg].mean())
    if abs(dop_pos - dop_neg) < MIN_SIDE_DOP_DIFFERENCE:
        return MeridianFix(False, method=method, correlation=r, n_pixels=n, n_inliers=n_in, rms_distance_rad=rms,
                           side_dop=(dop_pos, dop_neg),
                           reason=f"the half-meridians' mean DoP differ by {abs(dop_pos - dop_neg):.3f}: no sun side")
    sun_dir = u if dop_pos < dop_neg else -u
    with np.errstate(divide="ignore"):
        slope = float(u[1] / u[0]) if u[0] != 0 else float("inf")
    az = _azimuth_from_slope(slope, float(np.sign(sun_dir[0])), float(np.sign(sun_dir[1])))
    side = (min(dop_pos, dop_neg), max(dop_pos, dop_neg))
    return MeridianFix(True, az, method, r, slope, n, n_in, side, rms)


def _zenith_fit(cap: CapturedAlpha, mask: NDArray[np.bool_], sun_azimuth_rad: float, bounds_deg, n_starts: int,
                what: str) -> ZenithFix:
    n = int(mask.sum())
    if n < MIN_PATTERN_PIXELS:
        return ZenithFix(False, sun_azimuth_rad=sun_azimuth_rad, n_pixels=n,
                         reason=f"too few {what} pixels: {n} < {MIN_PATTERN_PIXELS}")
    z, a, al = cap.zenith_rad[mask], cap.azimuth_rad[mask], cap.alpha_rad[mask]

    def cost(zs: float) -> float:
        return float(np.sum(wrap_axial(thesis_aop(z, a, zs, sun_azimuth_rad) - al) ** 2))

    lo, hi = np.deg2rad(bounds_deg[0]), np.deg2rad(bounds_deg[1])
    zs, c = bounded_multistart(cost, float(lo), float(hi), n_starts)
    rms = float(np.sqrt(c / n))
    if not np.isfinite(c) or rms > np.deg2rad(MAX_RMS_RESIDUAL_DEG):
        return ZenithFix(False, zs, sun_azimuth_rad, c, rms, n,
                         reason=f"the model does not fit: RMS alpha residual {np.rad2deg(rms):.1f} deg")
    return ZenithFix(True, zs, sun_azimuth_rad, c, rms, n)


def solar_zenith_from_contours(img: StokesImage, R_ned_camera: ArrayLike, sun_azimuth_rad: float, *,
                               tol_deg: float = CONTOUR_TOL_DEG, bounds_deg: tuple[float, float] = (0.0, 90.0),
                               n_starts: int = N_STARTS, max_zenith_deg: float = 89.0,
                               captured: CapturedAlpha | None = None) -> ZenithFix:
    """Algorithm 5.7 (reconstructed): the sun's zenith angle from the ``alpha = +-45 deg``
    contours. The masks ``|alpha -+ 45 deg| < tol_deg`` of the captured alpha are outlined by
    ``cv2.findContours`` (all boundary points); over those pixels the cost
    ``sum wrap(thesis_aop(z, a; zs, sun_azimuth) - alpha)^2`` is minimized over ``zs`` within
    ``bounds_deg`` by ``fminbound`` on ``n_starts`` sub-intervals, the lowest kept (our
    multi-start rule). ``sun_azimuth_rad``: in the same level frame (5.6's result). The image
    must be 2-D. "No fix" when too few contour pixels or an RMS residual above
    ``MAX_RMS_RESIDUAL_DEG``."""
    cap = captured_alpha(img, R_ned_camera, max_zenith_deg) if captured is None else captured
    return _zenith_fit(cap, contour_mask(cap, tol_deg), float(sun_azimuth_rad), bounds_deg, n_starts,
                       "+-45 deg contour")


def solar_zenith_from_pattern(img: StokesImage, R_ned_camera: ArrayLike, sun_azimuth_rad: float, *,
                              min_dop: float = PATTERN_MIN_DOP, bounds_deg: tuple[float, float] = (0.0, 90.0),
                              n_starts: int = N_STARTS, max_zenith_deg: float = 89.0,
                              captured: CapturedAlpha | None = None) -> ZenithFix:
    """Algorithm 5.8 (reconstructed): as :func:`solar_zenith_from_contours` over every usable
    pixel of DoP above ``min_dop`` (the thesis' 0.4)."""
    cap = captured_alpha(img, R_ned_camera, max_zenith_deg) if captured is None else captured
    mask = cap.usable & (np.nan_to_num(cap.dop) > min_dop)
    return _zenith_fit(cap, mask, float(sun_azimuth_rad), bounds_deg, n_starts, f"DoP > {min_dop:g}")
