"""The thesis' compass and attitude algorithms (Shabayek 2012, ch. 5, algorithms 5.6 to 5.13),
**reconstructed from the issue's description of them** (the thesis text was not at hand): the
structure (which pixels, which fit, which minimizer) follows that description; every detail it
leaves open is our choice and is marked "our choice" below and in the docstrings.

All of them work on the thesis' angle of polarization ``alpha`` (eq. 3.1/3.2,
:func:`polnav.sky.rayleigh.thesis_aop`): the AoP of a sky point in its local frame ``(R, B)``
(:func:`polnav.sky.rayleigh.thesis_local_frame`: ``R`` horizontal toward increasing azimuth,
``B`` toward the zenith), 0 on the solar-antisolar meridian. :func:`captured_alpha` turns a
:class:`~polnav.camera.inverse.StokesImage` (measured E-vectors and rays in the camera frame)
and the camera's orientation ``R_ned_camera`` (camera vectors to NED, or to any level frame
whose x axis the caller chooses, e.g. a ground vehicle's level body frame when its yaw is
unknown) into that ``alpha`` and the sky point's zenith angle and azimuth.

* **5.6** :func:`solar_azimuth_from_meridian` -- the pixels with ``|alpha| <`` a threshold lie
  on the solar-antisolar meridian, a line through the zenith point of a zenith-looking image; a
  least-squares line through them when their x-y correlate, RANSAC otherwise; the antisolar
  half is the one of higher mean DoP; slope-to-azimuth rules give the solar azimuth.
* **5.7** :func:`solar_zenith_from_contours` -- the ``alpha = +-45 deg`` contours
  (``cv2.findContours``), then the sun's zenith angle by bounded scalar minimization (MATLAB
  ``fminbound`` = ``scipy.optimize.minimize_scalar(method="bounded")``) of
  ``sum wrap(model alpha - captured alpha)^2`` over the contour pixels.
* **5.8** :func:`solar_zenith_from_pattern` -- the same over every pixel with DoP above 0.4.
* **5.9** :func:`yaw_from_azimuth` -- ground-vehicle yaw: the ephemeris solar azimuth minus the
  azimuth 5.6 measures in the vehicle's level frame.
* **5.10 / 5.11** :func:`yaw_from_pattern` -- yaw by bounded scalar minimization of the
  mismatch between the model pattern and the captured one rotated by the candidate yaw, on
  the +-45 deg contours (5.10) or the DoP > 0.4 pattern (5.11).
* **5.12 / 5.13** :func:`attitude_from_pattern` -- the same with roll and pitch free as well,
  within caller-given bounds (``scipy.optimize.minimize``, bounded Powell by default, as
  MATLAB's ``fminsearchbnd``): two angles (5.12, e.g. roll and yaw, pitch pinned by equal
  bounds) or three (5.13). Found while reproducing: the AoP pattern depends on the attitude only
  through the sun's direction in the camera, so with three angles free the turn about the sun
  axis is unobservable; 5.13's answer is then fixed by the bounds (our tie-break, see there).

The mapping of the numbers 5.10 to 5.13 onto these variants is our reading of the description.
Residuals between axial angles are wrapped modulo 180 deg
(:func:`polnav.sky.rayleigh.wrap_half_pi`). Angles are radians unless named ``_deg``; azimuths
are from north (the level frame's x) toward east (its y), as CONVENTIONS.md, except the
``*_thesis_deg`` values, which are the thesis' azimuth "from east to north",
``azimuth_from_north - 90`` (:func:`thesis_azimuth_deg`).

Our choices, common to all: only samples that are ``valid``, finite, polarized (DoP at least
:data:`MIN_USABLE_DOP`: no AoP is defined without) and, where the attitude is known, look above
the local horizon (``zenith < max_zenith_deg``, default 89 deg) are used; a fit whose RMS alpha
residual exceeds :data:`MAX_RMS_RESIDUAL_DEG` is "no fix"; the "image plane" in which 5.6
fits its line is the equidistant zenith projection ``(z cos a, z sin a)`` of the rays in the
level frame (an ideal zenith-looking fisheye's image, for any real lens or mirror: meridians map
to lines through the zenith point); the fits and minimizations are deterministic (RANSAC draws
from a fixed seed). No loops over pixels: loops only over a handful of multi-starts (and, for
5.12 / 5.13, over the coarse grid of attitudes that picks the starts).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from polnav.camera.inverse import StokesImage
from polnav.errors import PolnavError
from polnav.geometry import (
    check_rotation,
    direction_ned,
    euler_zyx_to_matrix,
    matrix_to_euler_zyx,
    rotate_about_axis,
)
from polnav.sky.rayleigh import thesis_aop, wrap_half_pi

__all__ = [
    "AttitudeFix",
    "CapturedAlpha",
    "MeridianFix",
    "YawFix",
    "ZenithFix",
    "attitude_from_pattern",
    "azimuth_from_thesis_deg",
    "captured_alpha",
    "local_frame_aop",
    "solar_azimuth_from_meridian",
    "solar_zenith_from_contours",
    "solar_zenith_from_pattern",
    "thesis_azimuth_deg",
    "thesis_simulation_camera",
    "yaw_from_azimuth",
    "yaw_from_pattern",
]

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
#: 5.7: a pixel is on the +-45 deg contour masks when ``|alpha -+ 45 deg|`` is below this.
CONTOUR_TOL_DEG = 2.0
#: 5.8: the pattern pixels are those of DoP above this (the thesis' 0.4).
PATTERN_MIN_DOP = 0.4
#: Minimizations: at least this many pixels (our choice).
MIN_PATTERN_PIXELS = 20
#: Multi-start sub-intervals of the bounded scalar minimizations (our choice).
N_STARTS = 3
#: 5.12 / 5.13: the grid of starts is evaluated on at most about this many pixels (our choice).
GRID_PIXELS = 2000
#: Samples of DoP below this have no defined AoP (an unpolarized sky): not usable (our choice).
MIN_USABLE_DOP = 0.02
#: Above this root-mean-square alpha residual (deg) a minimization is "no fix" (our choice: a
#: pattern unrelated to the model gives about 52 deg, uniform residuals on (-90, 90]; the
#: thesis' noisier test images reach 10 to 20 deg at the +-45 deg contours).
MAX_RMS_RESIDUAL_DEG = 30.0


# -- the simulated camera ------------------------------------------------------------------
def thesis_simulation_camera(size: int = 128, bit_depth: int = 16):
    """The camera the reproductions simulate (our choice, the thesis' simulated images being
    plain ``size x size`` zenith-looking views): ``size x size`` pixels behind polnav's fisheye
    (:func:`~polnav.camera.presets.default_fisheye_spec` optics at 512 rows, scaled so 90 deg
    off axis lands at ``0.8 * size / 2`` px from the centre), one image per polarizer angle
    0/45/90 deg (the thesis' 3-CCD camera), ``bit_depth`` bits, looking up with the default
    mounting (image +x along body forward). Returns a :class:`~polnav.camera.camera.Camera`."""
    from dataclasses import replace

    from polnav.camera.camera import Camera
    from polnav.camera.presets import FISHEYE_F_PX, default_fisheye_spec
    from polnav.camera.spec import PolarizerSpec

    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 16:
        raise PolnavError(f"size must be an integer of at least 16 pixels, got {size!r}")
    f = FISHEYE_F_PX / 4 * size / 512  # the 612 x 512 preset's focal length, scaled
    K = np.array([[f, 0.0, (size - 1) / 2], [0.0, f, (size - 1) / 2], [0.0, 0.0, 1.0]])
    spec = replace(default_fisheye_spec(612, 512), width=int(size), height=int(size), K=K, bit_depth=int(bit_depth),
                   polarizer=PolarizerSpec(layout="stack", pattern_deg=None, angles_deg=(0.0, 45.0, 90.0)))
    return Camera(spec)


# -- conventions ---------------------------------------------------------------------------
def thesis_azimuth_deg(azimuth_from_north_deg: ArrayLike) -> NDArray[np.float64]:
    """The thesis' azimuth "from east to north" (its tables), CONVENTIONS.md:
    ``azimuth_from_north - 90``, wrapped into [-180, 180) degrees."""
    return np.mod(np.asarray(azimuth_from_north_deg, float) - 90.0 + 180.0, 360.0) - 180.0


def azimuth_from_thesis_deg(thesis_azimuth: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`thesis_azimuth_deg`: azimuth from north toward east, [0, 360) degrees."""
    return np.mod(np.asarray(thesis_azimuth, float) + 90.0, 360.0)


# -- results -------------------------------------------------------------------------------
@dataclass(frozen=True)
class CapturedAlpha:
    """Per-sample thesis ``alpha`` (radians, (-pi/2, pi/2]), the sky point's zenith angle and
    azimuth in the level frame, the DoP, and ``usable`` (valid, finite, above the horizon);
    arrays of the image's sample shape (NaN where not usable)."""

    alpha_rad: NDArray[np.float64]
    zenith_rad: NDArray[np.float64]
    azimuth_rad: NDArray[np.float64]
    dop: NDArray[np.float64]
    usable: NDArray[np.bool_]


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
        """The thesis' "from east to north" value, ``azimuth_from_north - 90`` (CONVENTIONS)."""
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


# -- the captured alpha --------------------------------------------------------------------
def local_frame_aop(e_vectors_camera: ArrayLike, rays_camera: ArrayLike, R_ned_camera: ArrayLike
                    ) -> tuple[NDArray, NDArray, NDArray]:
    """The thesis ``alpha`` of measured E-vectors: ``(alpha_rad, zenith_rad, azimuth_rad)``.

    ``e_vectors_camera``, ``rays_camera`` ``(..., 3)`` in the camera frame; ``R_ned_camera``
    ``(3, 3)`` maps camera vectors to NED (or to the level frame the azimuths are to be in). The
    E-vector is taken to the world, projected on the sky point's local frame ``(R, B)``
    (:func:`~polnav.sky.rayleigh.thesis_local_frame`): ``alpha = atan((E.B) / (E.R))`` wrapped
    into (-pi/2, pi/2]. Zenith in [0, pi], azimuth in [0, 2 pi) from north toward east."""
    R = np.asarray(R_ned_camera, float)
    return _alpha_world(_rotate(R, e_vectors_camera), _rotate(R, rays_camera))


def _rotate(R: NDArray, v: ArrayLike) -> NDArray:
    """``v @ R.T`` for ``(..., 3)`` vectors, by component (numpy's matmul with a 3-long inner
    axis is several times slower on large stacks)."""
    v = np.asarray(v, float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([R[k, 0] * x + R[k, 1] * y + R[k, 2] * z for k in range(3)], -1)


def _alpha_world(e: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``alpha`` of world E-vectors ``e`` at unit world directions ``d`` (NED), with the
    zenith angle and azimuth of ``d``; the local frame written out (no trigonometry on it)."""
    dn, de, dd = d[..., 0], d[..., 1], d[..., 2]
    h = np.hypot(dn, de)
    with np.errstate(invalid="ignore", divide="ignore"):
        ca, sa = dn / h, de / h
    # R = (-sin a, cos a, 0); B = (-cos z cos a, -cos z sin a, -sin z), cos z = -dd, sin z = h
    e_r = -e[..., 0] * sa + e[..., 1] * ca
    e_b = dd * (e[..., 0] * ca + e[..., 1] * sa) - e[..., 2] * h
    alpha = wrap_half_pi(np.arctan2(e_b, e_r))
    zen = np.arctan2(h, -dd)
    az = np.mod(np.arctan2(de, dn), 2 * np.pi)
    return alpha, zen, az


def _check_image(img: StokesImage) -> None:
    if not isinstance(img, StokesImage):
        raise PolnavError(f"expected a StokesImage, got {type(img).__name__}")


def captured_alpha(img: StokesImage, R_ned_camera: ArrayLike, max_zenith_deg: float = 89.0,
                   min_dop: float = MIN_USABLE_DOP) -> CapturedAlpha:
    """The captured thesis ``alpha`` of every sample (see :func:`local_frame_aop`), for a
    camera whose orientation ``R_ned_camera`` is known (a level ground vehicle with a
    zenith-looking camera: its ``R_body_camera``, the azimuths then from the vehicle's forward
    axis). Samples outside the FOV, invalid, or at or below ``max_zenith_deg`` from the zenith
    (the ground, our choice), or of DoP below ``min_dop`` (no defined AoP, our choice) are not
    ``usable`` and are NaN."""
    _check_image(img)
    R = check_rotation(R_ned_camera, "R_ned_camera")
    shape = np.shape(img.valid)
    dop = img.dop
    up = -(R[2, 0] * img.rays[..., 0] + R[2, 1] * img.rays[..., 1] + R[2, 2] * img.rays[..., 2])  # cos(zenith)
    with np.errstate(invalid="ignore"):
        usable = (np.asarray(img.valid, bool) & np.isfinite(up) & (up > np.cos(np.deg2rad(max_zenith_deg)))
                  & np.isfinite(dop) & (np.nan_to_num(dop) >= min_dop))
    idx = np.flatnonzero(usable)
    sub = img.take(idx)  # the trigonometry on the usable samples only
    a_s, z_s, az_s = local_frame_aop(sub.e_vectors(), sub.rays, R)
    out = [np.full(int(np.prod(shape)), np.nan) for _ in range(4)]
    for o, v in zip(out, (a_s, z_s, az_s, dop.ravel()[idx]), strict=True):
        o[idx] = v
    alpha, zen, az, dop_u = (o.reshape(shape) for o in out)
    return CapturedAlpha(alpha, zen, az, dop_u, usable)


# -- 5.6 -----------------------------------------------------------------------------------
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


# -- 5.7 / 5.8 -----------------------------------------------------------------------------
def _contour_mask(cap: CapturedAlpha, tol_deg: float) -> NDArray[np.bool_]:
    """Pixels on the outlines (``cv2.findContours``, every boundary point) of the thresholded
    masks ``|alpha - 45 deg| < tol`` and ``|alpha + 45 deg| < tol`` (wrapped modulo 180)."""
    if cap.alpha_rad.ndim != 2:
        raise PolnavError("the +-45 deg contours need a 2-D image (not a flattened StokesImage.take)")
    alpha = np.nan_to_num(cap.alpha_rad, nan=0.0)
    out = np.zeros(alpha.shape, np.uint8)
    for sign in (1.0, -1.0):
        m = (cap.usable & (np.abs(wrap_half_pi(alpha - sign * np.pi / 4)) < np.deg2rad(tol_deg))).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        if contours:
            pts = np.concatenate(contours).reshape(-1, 2)  # (x = column, y = row)
            out[pts[:, 1], pts[:, 0]] = 1
    return out.astype(bool) & cap.usable


def _bounded_multistart(f, lo: float, hi: float, n_starts: int) -> tuple[float, float]:
    """MATLAB ``fminbound`` on ``n_starts`` equal sub-intervals of ``[lo, hi]``, the lowest kept
    (our multi-start rule). Returns ``(x, f(x))``."""
    edges = np.linspace(lo, hi, max(1, n_starts) + 1)
    best = (float("nan"), float("inf"))
    for a, b in itertools.pairwise(edges):
        if b <= a:
            x = float(a)
            best = min(best, (x, float(f(x))), key=lambda t: t[1])
            continue
        res = minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-6})
        if res.fun < best[1]:
            best = (float(res.x), float(res.fun))
    return best


def _zenith_fit(cap: CapturedAlpha, mask: NDArray[np.bool_], sun_azimuth_rad: float, bounds_deg, n_starts: int,
                what: str) -> ZenithFix:
    n = int(mask.sum())
    if n < MIN_PATTERN_PIXELS:
        return ZenithFix(False, sun_azimuth_rad=sun_azimuth_rad, n_pixels=n,
                         reason=f"too few {what} pixels: {n} < {MIN_PATTERN_PIXELS}")
    z, a, al = cap.zenith_rad[mask], cap.azimuth_rad[mask], cap.alpha_rad[mask]

    def cost(zs: float) -> float:
        return float(np.sum(wrap_half_pi(thesis_aop(z, a, zs, sun_azimuth_rad) - al) ** 2))

    lo, hi = np.deg2rad(bounds_deg[0]), np.deg2rad(bounds_deg[1])
    zs, c = _bounded_multistart(cost, float(lo), float(hi), n_starts)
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
    return _zenith_fit(cap, _contour_mask(cap, tol_deg), float(sun_azimuth_rad), bounds_deg, n_starts,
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


# -- 5.9 to 5.13 ---------------------------------------------------------------------------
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
        mask = _contour_mask(cap, tol_deg)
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
        alpha, z, a = _alpha_world(_rotate(R_nc, e_cam), _rotate(R_nc, d_cam))
        return float(np.sum(wrap_half_pi(thesis_aop(z, a, sun_zenith_rad, sun_azimuth_rad) - alpha) ** 2))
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
    _check_image(img)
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
    y, c = _bounded_multistart(lambda y: f(roll_rad, pitch_rad, y), np.deg2rad(lo), np.deg2rad(hi), k)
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
    _check_image(img)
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
