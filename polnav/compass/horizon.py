"""Roll and pitch from the horizon found by polarization (thesis sections 2.2.2 and 2.2.6).

The sky is strongly polarized with a smooth AoP field; the ground is weakly polarized and its
measured AoP is rough (its small polarized part drowns in the noise). So:

1. **Segmentation.** A sample is *sky* when its local DoP (a ``window x window`` box mean of the
   valid samples, by ``cv2.boxFilter`` sums) is at least ``dop_min`` and the local AoP coherence (the mean
   resultant length of ``(cos 2 AoP, sin 2 AoP)`` over the same window, 1 for a smooth field,
   near 0 for noise) is at least ``coherence_min``; any other valid sample is *ground*.
2. **Transitions.** ``n_lines`` radial lines from the image centre (the sample closest to the
   optical axis) are sampled every half sample with ``cv2.remap``. On each line the sky/ground
   split is the outermost one beyond which the line is ground to the end of the field of view
   (scanning inward, the maximum of ``cumsum(ground - 5 sky)``: an unpolarized patch inside
   the sky, such as the region around the sun, is passed over; a 1-D step fit, robust to
   isolated misclassified samples); it is kept when the
   samples just inside are mostly sky and at least ``min_ground_run`` samples beyond it are
   mostly ground. The split is refined to a fraction of a sample where the polarized intensity
   ``P = |(S1, S2)|`` (linear in the sky fraction of a sample straddling the edge, the ground's
   own ``P`` being negligible) crosses half-way between its sky and ground levels.
3. **Rays.** Each transition is back-projected by interpolating the image's ``rays``; horizon
   rays ``d`` satisfy ``up . d = 0``.
4. **Plane fit.** RANSAC on pairs (``up = unit(d1 x d2)``, inliers ``|up . d| <
   sin(inlier_threshold_rad)``), then least squares (the smallest eigenvector of
   ``A = sum d d^T`` over the inliers, re-selecting the inliers once). ``up`` is signed toward
   the sky side of the transitions. Its covariance is ``T (sigma^2 (T^T A T)^-1 + floor) T^T``,
   ``T`` a basis of the tangent plane at ``up``, ``sigma^2 = sum r^2 / (n - 2)`` from the inlier
   residuals times ``1 + 2 sum rho_k`` (their autocorrelation along the horizon: neighbouring
   lines share samples and the edge's pixel-grid aliasing varies slowly along it), plus ``sigma_floor_rad^2`` per tangent axis for the edge localization's systematic
   part, which the residuals cannot show.
5. **Roll/pitch.** ``up_body = R_body_camera @ up_camera = (Ry(pitch) Rx(roll))^T [0, 0, -1]``,
   so ``roll = atan2(-u_y, -u_z)``, ``pitch = atan2(u_x, hypot(u_y, u_z))``; the covariance is
   propagated with the Jacobian of that map. The inverse of
   :func:`polnav.compass.ambiguity.up_in_camera`.

No fix (``valid`` False, with a ``reason``) when too few horizon points are found (the horizon
is outside the field of view), too few of them are inliers, or the fit is degenerate (the
points span too little of the horizon).

Frames: ``up_camera`` in the OpenCV camera frame of ``img.rays``; roll and pitch of the body
(FRD) relative to NED, aerospace ZYX (docs/conventions.md); yaw is not observable from the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.inverse import StokesImage
from polnav.errors import PolnavError
from polnav.geometry import check_rotation

__all__ = ["HorizonFix", "estimate_roll_pitch", "roll_pitch_from_up", "sky_mask"]

#: Radial sampling step along each line, in samples of the image grid.
_STEP = 0.5
#: Weight of a sky sample against a ground one beyond a transition (see _horizon_points).
_OUTER_PENALTY = 5.0


@dataclass(frozen=True)
class HorizonFix:
    """Roll and pitch (radians, body FRD to NED, ZYX) with their covariance ``cov`` 2x2
    (rad^2, order roll, pitch), the estimated zenith ``up_camera`` (unit, camera frame), the
    number of horizon points found (``n_points``) and the fraction of them that fit the plane
    (``inlier_fraction``). ``valid`` False means no fix: ``reason`` says why, and the angles,
    ``cov`` and ``up_camera`` are NaN."""

    valid: bool
    reason: str
    roll_rad: float
    pitch_rad: float
    cov: NDArray[np.float64]
    up_camera: NDArray[np.float64]
    n_points: int
    inlier_fraction: float


def _no_fix(reason: str, n_points: int = 0, inlier_fraction: float = 0.0) -> HorizonFix:
    nan = float("nan")
    return HorizonFix(False, reason, nan, nan, np.full((2, 2), nan), np.full(3, nan), int(n_points),
                      float(inlier_fraction))


def roll_pitch_from_up(up_body: ArrayLike, cov_body: ArrayLike | None = None
                       ) -> tuple[float, float, NDArray[np.float64]]:
    """Roll and pitch (radians) from the zenith direction in the body frame (FRD),
    ``up_body = (Ry(pitch) Rx(roll))^T [0, 0, -1]``, and the 2x2 covariance propagated from the
    3x3 ``cov_body`` of ``up_body`` (NaN when it is None)."""
    u = np.asarray(up_body, dtype=np.float64)
    if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) == 0:
        raise PolnavError(f"up_body must be a finite non-zero 3-vector, got {u.tolist()}")
    u = u / np.linalg.norm(u)
    rho = float(np.hypot(u[1], u[2]))
    roll = float(np.arctan2(-u[1], -u[2]))
    pitch = float(np.arctan2(u[0], rho))
    if cov_body is None:
        return roll, pitch, np.full((2, 2), np.nan)
    if rho < 1e-9:  # pitch +-90 deg: roll undefined
        return roll, pitch, np.full((2, 2), np.inf)
    J = np.array([[0.0, u[2] / rho**2, -u[1] / rho**2],
                  [rho, -u[0] * u[1] / rho, -u[0] * u[2] / rho]])
    C = np.asarray(cov_body, dtype=np.float64)
    return roll, pitch, J @ C @ J.T


def _masked(x: NDArray, valid: NDArray[np.bool_]) -> NDArray[np.float32]:
    """``x`` where ``valid``, else 0, as float32."""
    out = np.zeros(valid.shape, np.float32)
    np.copyto(out, x, casting="same_kind", where=valid)
    return out


def _nanmedian_rows(x: NDArray, keep: NDArray[np.bool_]) -> NDArray:
    """Median of each row's ``x[keep]`` (NaN for a row with none): ``np.nanmedian`` of the masked
    rows, by one sort (NaN sorts last)."""
    v = np.sort(np.where(keep, x, np.nan), axis=1)
    n = keep.sum(1)
    rows = np.arange(len(v))
    lo, hi = v[rows, np.maximum(n - 1, 0) // 2], v[rows, n // 2 - (n == 0)]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def _classify(img: StokesImage, window: int, dop_min: float, coherence_min: float
              ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float32]]:
    """``(sky, ground, P)`` of :func:`sky_mask`, ``P = |(S1, S2)|`` (0 off the valid samples),
    in float32 (the box means are float32 anyway). The tests on the means compare their box
    sums: ``sum(DoP) >= dop_min sum(1)``, ``|sum(S1, S2) / P| >= coherence_min sum(1)``."""
    valid = np.asarray(img.valid, bool) & np.isfinite(img.rays[..., 0])
    s0, s1, s2 = (_masked(img.stokes[..., i], valid) for i in range(3))
    p = np.sqrt(s1 * s1 + s2 * s2)
    dop, c2, n2 = (np.zeros(valid.shape, np.float32) for _ in range(3))
    np.divide(p, s0, out=dop, where=s0 > 0)
    polarized = p > 0
    np.divide(s1, p, out=c2, where=polarized)
    np.divide(s2, p, out=n2, where=polarized)

    def box(x: NDArray) -> NDArray:
        return cv2.boxFilter(x, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)

    n = box(valid.astype(np.float32))
    mc, ms = box(c2), box(n2)
    sky = valid & (box(dop) >= dop_min * n) & (mc * mc + ms * ms >= (coherence_min * n) ** 2)
    return sky, valid & ~sky, p


def sky_mask(img: StokesImage, *, window: int = 5, dop_min: float = 0.1,
             coherence_min: float = 0.8) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """``(sky, ground)`` boolean ``(h, w)`` maps of the valid samples by polarization: sky where
    the local mean DoP is at least ``dop_min`` and the local coherence of ``2 AoP`` (mean
    resultant length over a ``window x window`` box) is at least ``coherence_min``."""
    sky, ground, _ = _classify(img, window, dop_min, coherence_min)
    return sky, ground


def _remap(a: NDArray, mx: NDArray, my: NDArray, interp: int) -> NDArray:
    out = cv2.remap(np.ascontiguousarray(a, dtype=np.float32), mx, my, interp, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=0.0)
    return out.astype(np.float64)


def _counts(x: NDArray[np.bool_]) -> NDArray[np.int32]:
    """Prefix counts along the lines, ``c[:, j]`` = number of True in ``x[:, :j]`` (``(n, m + 1)``)."""
    c = np.zeros((x.shape[0], x.shape[1] + 1), np.int32)
    np.cumsum(x, axis=1, dtype=np.int32, out=c[:, 1:])
    return c


def _edge(pv: NDArray, wv: NDArray, k: NDArray, run: int) -> NDArray:
    """The edge on each line, in samples along it (NaN where none), from the polarized intensity
    ``pv`` and the valid fraction ``wv`` (bilinear, ``(lines, n)``) about the sky/ground split
    ``k``: where ``P`` crosses half-way between its sky level (the median 3 to ``run`` + 1
    samples inside ``k``) and its ground level (2 to ``run`` samples beyond, the fully valid
    ones; 0 when the ground run is all at the rim), the outermost crossing in ``[k - 4, k + 3]``
    interpolated linearly."""
    n = pv.shape[1]
    li = np.arange(len(k))[:, None]
    off = np.arange(2, run + 1)[None, :]
    p_sky = np.median(pv[li, np.clip(k[:, None] - off - 1, 0, n - 1)], axis=1)
    g_idx = np.clip(k[:, None] + off, 0, n - 1)
    p_gnd = _nanmedian_rows(pv[li, g_idx], wv[li, g_idx] > 0.999)
    half = 0.5 * (p_sky + np.nan_to_num(p_gnd, nan=0.0))
    # the outermost j with P[j] >= half > P[j + 1]
    j = np.clip(k[:, None] + np.arange(-4, 4)[None, :], 0, n - 2)
    a, b = pv[li, j], pv[li, j + 1]
    cross = (a >= half[:, None]) & (b < half[:, None]) & (wv[li, j] > 0.999) & (wv[li, j + 1] > 0.999)
    last = (cross.shape[1] - 1 - np.argmax(cross[:, ::-1], axis=1))[:, None]
    aa, bb = np.take_along_axis(a, last, 1)[:, 0], np.take_along_axis(b, last, 1)[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.clip((aa - half) / (aa - bb), 0.0, 1.0)
    return np.where(cross.any(1) & (p_sky > 0), np.take_along_axis(j, last, 1)[:, 0] + frac, np.nan)


def _horizon_points(img: StokesImage, n_lines: int, window: int, dop_min: float, coherence_min: float,
                    min_ground_run: float) -> tuple[NDArray, NDArray]:
    """Horizon rays ``(n, 3)`` and rays a few samples on their sky side ``(n, 3)``."""
    h, w = img.valid.shape
    sky, ground, p = _classify(img, window, dop_min, coherence_min)
    valid = sky | ground
    if not valid.any():
        return np.empty((0, 3)), np.empty((0, 3))
    iz = int(np.argmax(np.where(valid, img.rays[..., 2], -np.inf)))
    r0, c0 = divmod(iz, w)
    run = int(np.ceil(min_ground_run / _STEP))
    # the lines end past the farthest valid sample (what lies beyond is neither sky nor ground
    # and changes nothing below): the farthest corner of their bounding box, plus the windows
    rows, cols = np.flatnonzero(valid.any(1)), np.flatnonzero(valid.any(0))
    reach = max(np.hypot(r - r0, c - c0) for r in (rows[0], rows[-1]) for c in (cols[0], cols[-1]))
    n_r = min(int(np.ceil(np.hypot(h, w) / _STEP)), int(np.ceil((reach + 2.0) / _STEP)) + run + 6)
    phi = np.arange(n_lines) * (2 * np.pi / n_lines)
    rad = np.arange(n_r) * _STEP
    mx = (c0 + np.cos(phi)[:, None] * rad[None, :]).astype(np.float32)
    my = (r0 + np.sin(phi)[:, None] * rad[None, :]).astype(np.float32)
    sky_c = _counts(cv2.remap(sky.view(np.uint8), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT) > 0)
    gnd_c = _counts(cv2.remap(ground.view(np.uint8), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT) > 0)
    # outermost transition: scanning inward from the line's end, each ground sample counts +1 and
    # each sky sample -outer_penalty; k maximizes that (ties: outermost), so what lies beyond k
    # is ground up to the end of the field of view (an unpolarized patch inside the sky, e.g.
    # around the sun, is followed by sky again and is passed over). The score beyond k is the
    # line's total minus the prefix before k, so k is the outermost minimum of the prefix.
    prefix = gnd_c - int(_OUTER_PENALTY) * sky_c
    k = n_r - np.argmin(prefix[:, ::-1], axis=1)  # samples [k, n) ground

    def count(c: NDArray, lo: NDArray, hi: NDArray) -> NDArray:  # True samples in [lo, hi) of each line
        at = lambda i: np.take_along_axis(c, np.clip(i, 0, n_r)[:, None], 1)[:, 0]  # noqa: E731
        return at(hi) - at(lo)

    ok = ((k > run) & (k + run <= n_r) & (count(gnd_c, k, k + run) >= 0.8 * run)
          & (count(sky_c, k - run, k) >= 0.8 * run))
    if not ok.any():
        return np.empty((0, 3)), np.empty((0, 3))
    lines = np.flatnonzero(ok)
    # sub-sample refinement on the polarized intensity P (bilinear along the line)
    pv = _remap(p, mx[lines], my[lines], cv2.INTER_LINEAR)
    wv = _remap(valid.astype(np.float32), mx[lines], my[lines], cv2.INTER_LINEAR)
    r_edge = _edge(pv, wv, k[lines], run) * _STEP
    keep = np.isfinite(r_edge)
    lines, r_edge = lines[keep], r_edge[keep]
    if not len(lines):
        return np.empty((0, 3)), np.empty((0, 3))
    rays = [_masked(img.rays[..., i], valid) for i in range(3)]

    def rays_at(radius: NDArray) -> NDArray:
        x = (c0 + np.cos(phi[lines]) * radius).astype(np.float32)[None, :]
        y = (r0 + np.sin(phi[lines]) * radius).astype(np.float32)[None, :]
        d = np.stack([_remap(r, x, y, cv2.INTER_LINEAR)[0] for r in rays], -1)
        n = np.linalg.norm(d, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0.5, d / n, np.nan)

    d = rays_at(r_edge)
    d_sky = rays_at(np.maximum(r_edge - 3.0, 0.0))
    good = np.isfinite(d).all(1) & np.isfinite(d_sky).all(1)
    return d[good], d_sky[good]


def _correlation_inflation(r: NDArray, max_lag: int = 30) -> float:
    """``1 + 2 sum rho_k`` (at least 1): the variance inflation of a mean of residuals ``r``
    (ordered along the horizon) whose neighbours are correlated with autocorrelation ``rho_k``,
    summed up to the first non-positive lag (the effective number of independent points is
    ``n`` over this)."""
    x = r - r.mean()
    v = float(x @ x)
    if len(x) < 4 or v == 0:
        return 1.0
    total = 0.0
    for k in range(1, min(max_lag, len(x) // 2) + 1):
        rho = float(x[:-k] @ x[k:]) / v
        if rho <= 0:
            break
        total += rho
    return 1.0 + 2.0 * total


def _plane_normal(d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Smallest eigenvector of ``sum d d^T`` and the eigen decomposition ``(n, evals, evecs)``."""
    A = d.T @ d
    evals, evecs = np.linalg.eigh(A)
    return evecs[:, 0], evals, evecs


def estimate_roll_pitch(img: StokesImage, R_body_camera: ArrayLike, *, n_lines: int = 360, window: int = 5,
                        dop_min: float = 0.1, coherence_min: float = 0.8, min_ground_run: float = 3.0,
                        inlier_threshold_rad: float = np.deg2rad(1.0), ransac_iterations: int = 300,
                        min_points: int = 20, min_inlier_fraction: float = 0.5,
                        min_spread_rad: float = np.deg2rad(20.0), sigma_floor_rad: float = np.deg2rad(0.25),
                        rng: np.random.Generator | int | None = 0) -> HorizonFix:
    """Roll and pitch of the body from the horizon in a polarization image (module docstring).

    ``img``: a 2-D (grid) :class:`StokesImage`; ``R_body_camera`` maps its camera frame to the
    body (FRD). ``n_lines`` radial search lines; ``window`` (odd, samples), ``dop_min`` and
    ``coherence_min`` the sky test; ``min_ground_run`` samples of ground needed beyond a
    transition; RANSAC with ``ransac_iterations`` pairs and ``inlier_threshold_rad``; no fix
    below ``min_points`` horizon points, ``min_inlier_fraction`` inliers, or when the inliers
    span less than ``min_spread_rad`` about ``up`` in their second direction (degenerate).
    ``sigma_floor_rad`` is added in quadrature to each tangent axis of ``up`` (systematic edge
    localization). ``rng``: RANSAC sampling (seeded by default: repeatable results)."""
    if not isinstance(img, StokesImage):
        raise PolnavError(f"img must be a StokesImage, got {type(img).__name__}")
    if img.stokes.ndim != 3 or img.valid.ndim != 2:
        raise PolnavError("img must be a 2-D image grid (h, w), not a 1-D subset")
    R_bc = check_rotation(R_body_camera, "R_body_camera")
    for name, x, lo in (("n_lines", n_lines, 8), ("window", window, 1), ("ransac_iterations", ransac_iterations, 1),
                        ("min_points", min_points, 3)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < lo:
            raise PolnavError(f"{name} must be an integer >= {lo}, got {x!r}")
    if window % 2 == 0:
        raise PolnavError(f"window must be odd, got {window}")
    for name, x in (("dop_min", dop_min), ("coherence_min", coherence_min), ("min_inlier_fraction", min_inlier_fraction)):
        if not np.isfinite(x) or not 0.0 <= x <= 1.0:
            raise PolnavError(f"{name} must be in [0, 1], got {x!r}")
    for name, x in (("inlier_threshold_rad", inlier_threshold_rad), ("min_ground_run", min_ground_run)):
        if not np.isfinite(x) or x <= 0:
            raise PolnavError(f"{name} must be positive, got {x!r}")
    if not np.isfinite(sigma_floor_rad) or sigma_floor_rad < 0 or not np.isfinite(min_spread_rad) or min_spread_rad < 0:
        raise PolnavError("sigma_floor_rad and min_spread_rad must be finite and >= 0")

    d, d_sky = _horizon_points(img, int(n_lines), int(window), float(dop_min), float(coherence_min),
                               float(min_ground_run))
    n = len(d)
    if n < min_points:
        return _no_fix(f"too few horizon points ({n} < {min_points}): the horizon is not in view", n)
    gen = np.random.default_rng(rng)
    thr = np.sin(inlier_threshold_rad)
    i = gen.integers(0, n, size=(int(ransac_iterations), 2))
    N = np.cross(d[i[:, 0]], d[i[:, 1]])
    norm = np.linalg.norm(N, axis=1)
    ok = norm > np.sin(np.deg2rad(2.0))
    if not ok.any():
        return _no_fix("degenerate horizon: the points are nearly collinear", n)
    N = N[ok] / norm[ok, None]
    counts = (np.abs(N @ d.T) < thr).sum(1)
    up = N[int(np.argmax(counts))]
    inl = np.abs(d @ up) < thr
    for _ in range(2):
        if inl.sum() < 3:
            break
        up, evals, evecs = _plane_normal(d[inl])
        inl = np.abs(d @ up) < thr
    m = int(inl.sum())
    frac = m / n
    if m < min_points or frac < min_inlier_fraction:
        return _no_fix(f"too few inliers ({m} of {n} horizon points)", n, frac)
    up, evals, evecs = _plane_normal(d[inl])
    # degenerate: the inliers must spread about up in both tangent directions
    spread = np.sqrt(evals[1] / m)
    if spread < np.sin(min_spread_rad):
        return _no_fix(f"degenerate horizon: the points span too little of it ({np.rad2deg(spread):.1f} deg)", n, frac)
    if np.sum(d_sky[inl] @ up) < 0:
        up = -up
    T = evecs[:, 1:]
    r = d[inl] @ up
    sigma2 = float(r @ r) / max(m - 2, 1) * _correlation_inflation(r)
    cov_t = sigma2 * np.linalg.inv(T.T @ (d[inl].T @ d[inl]) @ T) + sigma_floor_rad**2 * np.eye(2)
    cov_cam = T @ cov_t @ T.T
    roll, pitch, cov = roll_pitch_from_up(R_bc @ up, R_bc @ cov_cam @ R_bc.T)
    return HorizonFix(True, "ok", roll, pitch, cov, up, n, frac)
