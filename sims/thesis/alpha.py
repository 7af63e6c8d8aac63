"""The thesis' angle of polarization ``alpha`` of captured images, its conventions, and the
pieces the algorithms share (thresholds, the +-45 deg contours, bounded multi-start
minimization). See :mod:`sims.thesis`."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from polnav.camera.inverse import StokesImage
from polnav.errors import PolnavError
from polnav.geometry import check_rotation, wrap_axial

__all__ = ["CONTOUR_TOL_DEG", "CapturedAlpha", "MAX_RMS_RESIDUAL_DEG", "MIN_PATTERN_PIXELS", "MIN_USABLE_DOP", "N_STARTS", "PATTERN_MIN_DOP", "alpha_world", "azimuth_from_thesis_deg", "bounded_multistart", "captured_alpha", "check_image", "contour_mask", "local_frame_aop", "rotate_vectors", "thesis_azimuth_deg"]


#: Minimizations: at least this many pixels (our choice).
MIN_PATTERN_PIXELS = 20
#: Multi-start sub-intervals of the bounded scalar minimizations (our choice).
N_STARTS = 3
#: Samples of DoP below this have no defined AoP (an unpolarized sky): not usable (our choice).
MIN_USABLE_DOP = 0.02
#: Above this root-mean-square alpha residual (deg) a minimization is "no fix" (our choice: a
#: pattern unrelated to the model gives about 52 deg, uniform residuals on (-90, 90]; the
#: thesis' noisier test images reach 10 to 20 deg at the +-45 deg contours).
MAX_RMS_RESIDUAL_DEG = 30.0
#: 5.7: a pixel is on the +-45 deg contour masks when ``|alpha -+ 45 deg|`` is below this.
CONTOUR_TOL_DEG = 2.0
#: 5.8: the pattern pixels are those of DoP above this (the thesis' 0.4).
PATTERN_MIN_DOP = 0.4


def thesis_azimuth_deg(azimuth_from_north_deg: ArrayLike) -> NDArray[np.float64]:
    """The thesis' azimuth "from east to north" (its tables), docs/conventions.md:
    ``azimuth_from_north - 90``, wrapped into [-180, 180) degrees."""
    return np.mod(np.asarray(azimuth_from_north_deg, float) - 90.0 + 180.0, 360.0) - 180.0


def azimuth_from_thesis_deg(thesis_azimuth: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`thesis_azimuth_deg`: azimuth from north toward east, [0, 360) degrees."""
    return np.mod(np.asarray(thesis_azimuth, float) + 90.0, 360.0)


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


def local_frame_aop(e_vectors_camera: ArrayLike, rays_camera: ArrayLike, R_ned_camera: ArrayLike
                    ) -> tuple[NDArray, NDArray, NDArray]:
    """The thesis ``alpha`` of measured E-vectors: ``(alpha_rad, zenith_rad, azimuth_rad)``.

    ``e_vectors_camera``, ``rays_camera`` ``(..., 3)`` in the camera frame; ``R_ned_camera``
    ``(3, 3)`` maps camera vectors to NED (or to the level frame the azimuths are to be in). The
    E-vector is taken to the world, projected on the sky point's local frame ``(R, B)``
    (:func:`~polnav.sky.rayleigh.thesis_local_frame`): ``alpha = atan((E.B) / (E.R))`` wrapped
    into (-pi/2, pi/2]. Zenith in [0, pi], azimuth in [0, 2 pi) from north toward east."""
    R = np.asarray(R_ned_camera, float)
    return alpha_world(rotate_vectors(R, e_vectors_camera), rotate_vectors(R, rays_camera))


def rotate_vectors(R: NDArray, v: ArrayLike) -> NDArray:
    """``v @ R.T`` for ``(..., 3)`` vectors, by component (numpy's matmul with a 3-long inner
    axis is several times slower on large stacks)."""
    v = np.asarray(v, float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([R[k, 0] * x + R[k, 1] * y + R[k, 2] * z for k in range(3)], -1)


def alpha_world(e: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``alpha`` of world E-vectors ``e`` at unit world directions ``d`` (NED), with the
    zenith angle and azimuth of ``d``; the local frame written out (no trigonometry on it)."""
    dn, de, dd = d[..., 0], d[..., 1], d[..., 2]
    h = np.hypot(dn, de)
    with np.errstate(invalid="ignore", divide="ignore"):
        ca, sa = dn / h, de / h
    # R = (-sin a, cos a, 0); B = (-cos z cos a, -cos z sin a, -sin z), cos z = -dd, sin z = h
    e_r = -e[..., 0] * sa + e[..., 1] * ca
    e_b = dd * (e[..., 0] * ca + e[..., 1] * sa) - e[..., 2] * h
    alpha = wrap_axial(np.arctan2(e_b, e_r))
    zen = np.arctan2(h, -dd)
    az = np.mod(np.arctan2(de, dn), 2 * np.pi)
    return alpha, zen, az


def check_image(img: StokesImage) -> None:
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
    check_image(img)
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


def contour_mask(cap: CapturedAlpha, tol_deg: float) -> NDArray[np.bool_]:
    """Pixels on the outlines (``cv2.findContours``, every boundary point) of the thresholded
    masks ``|alpha - 45 deg| < tol`` and ``|alpha + 45 deg| < tol`` (wrapped modulo 180)."""
    if cap.alpha_rad.ndim != 2:
        raise PolnavError("the +-45 deg contours need a 2-D image (not a flattened StokesImage.take)")
    alpha = np.nan_to_num(cap.alpha_rad, nan=0.0)
    out = np.zeros(alpha.shape, np.uint8)
    for sign in (1.0, -1.0):
        m = (cap.usable & (np.abs(wrap_axial(alpha - sign * np.pi / 4)) < np.deg2rad(tol_deg))).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        if contours:
            pts = np.concatenate(contours).reshape(-1, 2)  # (x = column, y = row)
            out[pts[:, 1], pts[:, 0]] = 1
    return out.astype(bool) & cap.usable


def bounded_multistart(f, lo: float, hi: float, n_starts: int) -> tuple[float, float]:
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
