"""The production sun-vector estimator: every usable sample of a polarization image says
``E . s = 0`` (Rayleigh: the E-vector is along ``s x d``), solved for the sun direction ``s``
in the **camera frame** (OpenCV: x right, y down, z along the optical axis), with a covariance,
a quality record, and "no fix" instead of a confident wrong answer.

Method:

1. Usable samples: valid (inside the field of view, not saturated, not dark), finite, DoP at
   least ``min_dop`` and a first-order AoP sigma ``sigma_i``
   (:meth:`~polnav.camera.inverse.StokesImage.aop_sigma`) of at most ``max_aop_sigma_deg``
   (beyond it the AoP is noise-dominated and the first-order model fails: a DoP above
   ``min_dop`` there is mostly the upward noise bias of the DoP). A huge image is thinned to at most
   ``max_pixels`` samples on a regular stride over the usable ones (deterministic).
2. Weighted least squares on a regular subset of at most ``INIT_PIXELS`` samples (it only has to
   start step 3 inside the basin of the full-data optimum): ``s`` = the eigenvector of the
   smallest eigenvalue of ``A = sum w_i E_i E_i^T``, first with ``w_i = 1 / sigma_i^2``, then
   iteratively reweighted with ``w_i = psi_i / (sigma_i^2 b_i^2)``, ``b_i = (d_i x E_i) . s``
   (so that ``var(E_i . s) = sigma_i^2 b_i^2`` to first order) and ``psi_i`` Tukey's biweight of
   the normalized residual scaled by its robust spread (clouds, trees, buildings and the ground
   get weight 0), until ``s`` turns by less than ``INIT_TOL_RAD``.
3. Maximum likelihood on all samples: Gauss-Newton on the tangent plane of ``s`` on the exact AoP
   residual ``delta_i(s) = atan((E_i . s) / ((d_i x E_i) . s))`` (the angle that turns the
   measured E-vector about ``d_i`` into the plane perpendicular to ``s``; to first order
   ``(E_i . s) / b_i``) of the inliers (``|delta_i| / sigma_i <= outlier_threshold * scale``,
   ``scale`` the robust spread (1.4826 MAD, at least 1) of all normalized residuals at the
   start of step 3), until the Gauss-Newton step is below ``GN_TOL_RAD``. As
   ``(d_i, E_i, d_i x E_i)`` is orthonormal, ``d delta_i / d s = (s x d_i) / |s x d_i|^2``: the
   normal equations are a few matrix products over ``(3, n)`` arrays.
4. Covariance: the inverse Fisher information of the inlier residuals at ``s``,
   ``B (J^T W J)^-1 B^T`` with ``J = d delta / d x`` on the tangent basis ``B`` of ``s`` and
   ``W = diag(1 / sigma_i^2)``: rank 2, in the tangent plane of ``s``. It is the noise model's
   covariance; ``quality.residual_rms`` (about 1 when the noise model holds) says how far to
   trust it. It does not contain spatially coherent errors, which do not average down over
   pixels: the DoFP superpixel's four analyzers see four rays, so an intensity gradient leaks
   into the AoP, nor clouds that pass as inliers. Bilinear demosaicing removes most of that
   bias; its neighbouring samples share raw pixels, so the estimator keeps only independent
   ones (:meth:`~polnav.camera.inverse.StokesImage.independent_samples`, every third row and
   column). Use ``method="interpolate"`` for DoFP frames (docs/compass.md has the figures), or,
   the same fix without a pass over the frame, the lattice of the candidates alone:
   ``stokes_lattice(camera, frames, sample_step(H, W, 3))`` (what ``observe_exposure`` does).

The eigenvector is sign-free: sun and anti-sun give the same E-vectors. Without a prior the
returned vector is the one with a positive dot product with the mean view direction of the
valid rays (the half of the sphere the camera sees) and ``ambiguous`` is True; resolving the sun
from the anti-sun (by the horizon, the intensity gradient or a prior) is a later step. With
``prior_sun_camera`` the sign is the one closer to the prior and ``ambiguous`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.inverse import StokesImage, e_vectors
from polnav.errors import PolnavError
from polnav.geometry import tangent_basis

__all__ = ["SunFix", "SunFixQuality", "estimate_sun_vector", "sample_step"]

#: Tukey biweight tuning constant (95 % efficiency under Gaussian noise).
TUKEY_C = 4.685
#: ``b_i^2 = ((d x E) . s)^2`` is floored here in the eigen weights (samples near the sun and
#: anti-sun, where ``b -> 0``, are nearly unpolarized anyway).
_B2_FLOOR = 1e-3


@dataclass(frozen=True)
class SunFixQuality:
    """Health of a sun fix.

    ``n_valid``: valid samples in the image; ``n_usable``: of those, with DoP >= ``min_dop``;
    ``n_used``: samples in the fit (after thinning); ``n_inliers``; ``mean_dop`` of the used
    samples; ``residual_rms``: RMS of the inlier AoP residuals divided by their sigma (about 1
    when the noise model is right); ``noise_scale``: robust spread (1.4826 MAD) of all
    normalized residuals; ``outlier_fraction`` of the used samples; ``eigen_ratio``: the two
    smallest eigenvalues' ratio ``l0 / l1`` of the final weighted ``sum w E E^T`` (near 1: the
    E-vectors do not pin ``s`` down); ``sigma_deg``: the larger standard deviation of the
    covariance, degrees; ``iterations``: reweighting plus Gauss-Newton iterations."""

    n_valid: int = 0
    n_usable: int = 0
    n_used: int = 0
    n_inliers: int = 0
    mean_dop: float = float("nan")
    residual_rms: float = float("nan")
    noise_scale: float = float("nan")
    outlier_fraction: float = float("nan")
    eigen_ratio: float = float("nan")
    sigma_deg: float = float("nan")
    iterations: int = 0


@dataclass(frozen=True)
class SunFix:
    """A sun-vector fix in the camera frame.

    ``valid``: False means "no fix" and ``reason`` says why (then ``sun_camera`` and
    ``cov_camera`` are NaN). ``sun_camera`` (3,) unit; ``cov_camera`` (3, 3), rank 2, in the
    tangent plane of ``sun_camera`` (radians^2); ``ambiguous``: True when the sun / anti-sun
    choice is not made (no prior); ``quality``: :class:`SunFixQuality`."""

    valid: bool
    reason: str | None
    sun_camera: NDArray[np.float64]
    cov_camera: NDArray[np.float64]
    ambiguous: bool
    quality: SunFixQuality


def _no_fix(reason: str, quality: SunFixQuality) -> SunFix:
    nan3 = np.full(3, np.nan)
    return SunFix(False, reason, nan3, np.full((3, 3), np.nan), True, quality)


#: Samples for the robust start (the maximum-likelihood steps then use all of them).
INIT_PIXELS = 4000
#: The reweighting of step 2 stops when the fix turns by less than this (radians); step 3
#: converges from there in a few steps.
INIT_TOL_RAD = 1e-4
#: Gauss-Newton stops when its step is below this (radians) and does not take it: about
#: 1e-7 rad from the optimum (the steps shrink about 1000-fold each), far below any sigma.
GN_TOL_RAD = 1e-6
#: Candidates looked at per sample kept (a 2-D stride changes the count in coarse steps).
CANDIDATE_FACTOR = 4.0


def sample_step(height: int, width: int, independent_step: int = 1, max_pixels: int = 50_000) -> int:
    """The stride, in samples of a ``height x width`` grid, between the candidates
    :func:`estimate_sun_vector` reads from it: the smallest multiple of ``independent_step``
    (the stride between independent samples: 3 for a full-frame interpolated DoFP image, 1 for
    superpixels, stacks and lattices of independent samples) that leaves at most about
    ``CANDIDATE_FACTOR x max_pixels`` candidates. So a camera's sample budget is known before its
    frame is read: ``stokes_lattice(camera, frames, sample_step(H, W, 3))`` is the image of the
    candidates of a full-frame interpolated one."""
    b = int(independent_step)
    return b * max(1, int(np.ceil(np.sqrt(height * width / b**2 / (CANDIDATE_FACTOR * max_pixels)))))


def _independent_stride(img: StokesImage) -> int:
    """Grid stride between independent samples of a 2-D image: 3 for interpolated channels on a
    grid whose pitch (pixels between neighbouring samples, from ``u``/``v``) is not a multiple of
    3 (neighbours share raw pixels), else 1 (a lattice of :func:`~polnav.camera.inverse.stokes_lattice`
    with such a step, superpixels, stacks)."""
    if not img.interpolated:
        return 1
    h, w = img.u.shape
    pitch = img.u[0, 1] - img.u[0, 0] if w > 1 else img.v[1, 0] - img.v[0, 0] if h > 1 else 3.0
    return 1 if round(float(pitch)) % 3 == 0 else 3


def _cross(a: NDArray, b: NDArray) -> NDArray:
    """Cross product of 3-vectors or of (3, n) column stacks (np.cross without its axis juggling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _residuals(E: NDArray, F: NDArray, s: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """AoP residuals ``delta = atan(a / b)`` (radians, in [-pi/2, pi/2]), ``a = E.s`` and ``b = F.s``
    (``E``, ``F`` (3, n))."""
    a, b = s @ E, s @ F
    with np.errstate(divide="ignore", invalid="ignore"):  # atan2(a sgn b, |b|) is atan(a / b), 2.5 x faster
        return np.nan_to_num(np.arctan(a / b), copy=False), a, b  # a = b = 0: atan2's 0


def _jacobian(D: NDArray, s: NDArray, T: NDArray, a: NDArray, b: NDArray) -> NDArray:
    """``J = d delta / d x`` (2, n) for ``s`` moved to ``unit(s + x @ T)``, ``T`` (2, 3) a basis
    near the tangent plane of ``s`` (the start's: the steps are small). As ``(d, E, F)`` is
    orthonormal, ``d delta / d s = (b E - a F) / (a^2 + b^2) = (s x d) / (a^2 + b^2)``, which lies
    in the tangent plane, so ``J_k = ((t_k x s) . d) / (a^2 + b^2)``."""
    return (_cross(T.T, s[:, None]).T @ D) / (a * a + b * b)


def _tukey(u: NDArray, c: float = TUKEY_C) -> NDArray:
    x = np.clip(1.0 - (u / c) ** 2, 0.0, None)
    return x * x


def _mad(z: NDArray) -> float:
    """1.4826 x the median of ``|z|`` (by one partition: faster than np.median)."""
    x, m = np.abs(z), z.size // 2
    x.partition(m)
    return 1.4826 * float(x[m] if z.size % 2 else 0.5 * (x[m] + x[:m].max()))


def _robust_scale(z: NDArray) -> float:
    return max(1.0, _mad(z))


def _smallest_eigvec(E: NDArray, w: NDArray) -> tuple[NDArray, NDArray]:
    vals, vecs = np.linalg.eigh((E * w) @ E.T)
    return vecs[:, 0], vals


def _gauss_newton(D, E, F, s, weight_fn, n_iter, tol):
    """Gauss-Newton on the tangent plane minimizing ``sum w_i delta_i^2``, ``w = weight_fn(delta)``
    at each step (normal equations ``J W J^T x = -J W delta``, accumulated by matrix products),
    the steps ``x`` on the start's tangent basis ``T`` (2, 3); stops when the step is below ``tol``
    (not taken). Returns ``s``, the number of steps solved and ``(delta, b, J, T)`` at ``s``."""
    T = tangent_basis(s).T
    for done in range(n_iter + 1):
        delta, a, b = _residuals(E, F, s)
        J = _jacobian(D, s, T, a, b)
        if done == n_iter:
            break
        Jw = J * weight_fn(delta)
        try:
            x = -np.linalg.solve(Jw @ J.T, Jw @ delta)
        except np.linalg.LinAlgError:
            break
        if np.linalg.norm(x) < tol:
            done += 1
            break
        s = s + x @ T
        s /= np.linalg.norm(s)
    return s, done, (delta, b, J, T)


def estimate_sun_vector(
    img: StokesImage,
    *,
    min_dop: float = 0.05,
    min_pixels: int = 200,
    prior_sun_camera: ArrayLike | None = None,
    max_pixels: int = 50_000,
    min_usable_fraction: float = 0.05,
    outlier_threshold: float = 3.5,
    min_inlier_fraction: float = 0.3,
    max_eigen_ratio: float = 0.5,
    max_sigma_deg: float = 10.0,
    max_aop_sigma_deg: float = 10.0,
    max_residual_rms: float = 3.0,
    max_iterations: int = 30,
) -> SunFix:
    """The sun direction in the camera frame from a :class:`~polnav.camera.inverse.StokesImage`
    of any camera model (its rays, E-vectors and validity mask are in the camera frame).

    See the module docstring for the method. "No fix" (``valid`` False, ``reason`` set) when:
    fewer than ``min_pixels`` valid samples (tiny mask, saturated or dark frame); DoP below
    ``min_dop`` on all but ``min_usable_fraction`` of the valid samples (overcast, no usable
    polarization); fewer than ``min_pixels`` usable samples; fewer than ``min_inlier_fraction``
    of them consistent with one sun, or inlier residuals more than ``max_residual_rms`` times
    the noise model's; a degenerate geometry (eigenvalue ratio ``l0 / l1`` above
    ``max_eigen_ratio``); or a standard deviation above ``max_sigma_deg``.

    ``prior_sun_camera``: a camera-frame vector that picks the sun / anti-sun sign (then
    ``ambiguous`` is False). ``max_pixels``: at most this many samples enter the fit, taken on
    a regular stride over the usable samples in raster order. Raises
    :class:`~polnav.errors.PolnavError` for bad arguments.
    """
    if not isinstance(img, StokesImage):
        raise PolnavError(f"estimate_sun_vector takes a StokesImage, got {type(img).__name__}")
    for name, x, lo, hi in (("min_dop", min_dop, 0.0, 1.0), ("min_usable_fraction", min_usable_fraction, 0.0, 1.0),
                            ("min_inlier_fraction", min_inlier_fraction, 0.0, 1.0),
                            ("max_eigen_ratio", max_eigen_ratio, 0.0, 1.0)):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not lo <= x < hi:
            raise PolnavError(f"{name} must be a number in [{lo}, {hi}), got {x!r}")
    for name, x in (("outlier_threshold", outlier_threshold), ("max_sigma_deg", max_sigma_deg),
                    ("max_aop_sigma_deg", max_aop_sigma_deg), ("max_residual_rms", max_residual_rms)):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not x > 0:
            raise PolnavError(f"{name} must be a positive number, got {x!r}")
    for name, x, lo in (("min_pixels", min_pixels, 3), ("max_pixels", max_pixels, 3),
                        ("max_iterations", max_iterations, 1)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < lo:
            raise PolnavError(f"{name} must be an integer >= {lo}, got {x!r}")
    if max_pixels < min_pixels:
        raise PolnavError(f"max_pixels ({max_pixels}) must be at least min_pixels ({min_pixels})")
    prior = None
    if prior_sun_camera is not None:
        prior = np.asarray(prior_sun_camera, dtype=np.float64)
        if prior.shape != (3,) or not np.all(np.isfinite(prior)) or np.linalg.norm(prior) == 0:
            raise PolnavError(f"prior_sun_camera must be a finite non-zero 3-vector, got {prior.tolist()}")

    # Candidates: a regular, deterministic subsample of independent samples (interpolated
    # channels: every third row and column), at most about CANDIDATE_FACTOR x max_pixels, every
    # k-th row and column of a 2-D image so that nothing runs over the full frame; only the valid
    # ones are gathered. Counts are estimated from the candidates (each stands for ``area``).
    if img.stokes.ndim == 3:
        base = _independent_stride(img)
        h, w = img.valid.shape
        k = sample_step(h, w, base, max_pixels)
        cand = np.flatnonzero(img.valid[::k, ::k])  # faster than np.nonzero
        if k > 1:  # back to the grid's flat index
            rows, cols = np.divmod(cand, -(-w // k))
            cand = k * (rows * w + cols)
        sub, area = img.take(cand), (k / base) ** 2
    else:
        flat = img.independent_samples()
        cand = np.flatnonzero(flat.valid.reshape(-1))
        step = int(np.ceil(max(cand.size, 1) / (CANDIDATE_FACTOR * max_pixels)))
        sub, area = flat.take(cand[::step]), float(step)
    rays, stokes = sub.rays, sub.stokes
    # finite rays and Stokes (a NaN or inf component makes the sum non-finite), S0 > 0
    valid = np.isfinite(rays @ np.ones(3) + stokes @ np.ones(3)) & (stokes[:, 0] > 0)
    n_valid = int(round(valid.sum() * area))
    if valid.sum() < min_pixels:
        return _no_fix(f"too few pixels: {n_valid} valid samples (inside the field of view, not saturated, "
                       f"not dark), need {min_pixels}", SunFixQuality(n_valid=n_valid))
    p2 = stokes[:, 1] ** 2 + stokes[:, 2] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        sig_all = sub.aop_sigma()
    usable = (valid & (p2 >= (min_dop * stokes[:, 0]) ** 2) & np.isfinite(sig_all) & (sig_all > 0)  # DoP >= min_dop
              & (sig_all <= np.deg2rad(max_aop_sigma_deg)))
    n_usable = int(round(usable.sum() * area))
    q = SunFixQuality(n_valid=n_valid, n_usable=n_usable)
    if usable.sum() < min_usable_fraction * valid.sum():
        return _no_fix(f"no usable polarization: DoP >= {min_dop} on only {n_usable} of {n_valid} valid samples "
                       "(overcast or unpolarized)", q)
    if usable.sum() < min_pixels:
        return _no_fix(f"too few pixels: {int(usable.sum())} samples with DoP >= {min_dop}, need {min_pixels}", q)

    idx = np.flatnonzero(usable)
    if idx.size > max_pixels:  # deterministic thinning on a regular stride
        idx = idx[:: int(np.ceil(idx.size / max_pixels))]
    # per-sample 3-vectors as contiguous (3, n) rows
    rays_used = np.take(rays, idx, axis=0)
    d = np.ascontiguousarray(rays_used.T)
    E = e_vectors(np.take(stokes, idx, axis=0), rays_used, np.take(sub.axes, idx, axis=0)).T
    F = _cross(d, E)  # the direction an AoP error turns E
    sig = np.take(sig_all, idx)
    isig2 = 1.0 / sig**2
    n = idx.size

    # 2. weighted least squares, then iteratively reweighted (Tukey on the normalized residuals),
    #    on a regular subset of at most INIT_PIXELS samples: it only has to start step 3 inside
    #    the basin of the full-data optimum, which step 3 then reaches on all samples.
    init = slice(None, None, max(1, int(np.ceil(n / INIT_PIXELS))))
    Ei, Fi = np.ascontiguousarray(E[:, init]), np.ascontiguousarray(F[:, init])
    sigi, isig2i = sig[init], isig2[init]
    s, _ = _smallest_eigvec(Ei, isig2i)
    iterations = 0
    for _ in range(max_iterations):
        delta, _, b = _residuals(Ei, Fi, s)
        z = delta / sigi
        w = _tukey(z / _robust_scale(z)) * isig2i / np.maximum(b * b, _B2_FLOOR)
        s_new, _ = _smallest_eigvec(Ei, w)
        iterations += 1
        change = np.linalg.norm(s_new - np.copysign(1.0, s @ s_new) * s)
        s = s_new
        if change < INIT_TOL_RAD:
            break

    # 3. maximum likelihood on all samples: Gauss-Newton on the inliers, by the robust spread of
    #    the normalized residuals at the start (taken at the first step, then kept)
    scale = None

    def inlier_weights(delta: NDArray) -> NDArray:
        nonlocal scale
        z = delta / sig
        scale = _robust_scale(z) if scale is None else scale
        return (np.abs(z) <= outlier_threshold * scale) * isig2

    s, k, (delta, b, J, T) = _gauss_newton(d, E, F, s, inlier_weights, max_iterations, GN_TOL_RAD)
    iterations += k

    # 4. covariance and quality
    z = delta / sig
    noise_scale = _mad(z)
    inl = np.abs(z) <= outlier_threshold * max(1.0, noise_scale)
    n_in = int(inl.sum())
    Wi = inl * isig2
    H = (J * Wi) @ J.T
    Bt = T.T - np.outer(s, s @ T.T)  # the steps' basis on the tangent plane of s: cov = B H^-1 B^T in any basis
    _, vals = _smallest_eigvec(E, Wi / np.maximum(b * b, _B2_FLOOR))
    ratio = float(vals[0] / vals[1]) if vals[1] > 0 else float("inf")
    try:
        cov2 = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        cov2 = np.full((2, 2), np.inf)
    cov = Bt @ cov2 @ Bt.T
    cov = 0.5 * (cov + cov.T)
    finite = np.all(np.isfinite(cov))
    sigma_deg = float(np.rad2deg(np.sqrt(np.max(np.linalg.eigvalsh(cov))))) if finite else float("inf")
    q = SunFixQuality(
        n_valid=n_valid, n_usable=n_usable, n_used=n, n_inliers=n_in,
        mean_dop=float(np.mean(np.sqrt(p2[idx]) / stokes[idx, 0])),
        residual_rms=float(np.sqrt(np.mean(z[inl] ** 2))) if n_in else float("nan"),
        noise_scale=noise_scale,
        outlier_fraction=1.0 - n_in / n,
        eigen_ratio=ratio, sigma_deg=sigma_deg, iterations=iterations,
    )
    if n_in < min_inlier_fraction * n or n_in < min_pixels:
        return _no_fix(f"no consistent sun: only {n_in} of {n} samples agree with the best fit "
                       f"(need {min_inlier_fraction:.0%} and {min_pixels})", q)
    if not q.residual_rms <= max_residual_rms:
        return _no_fix(f"no consistent sun: the inlier residuals are {q.residual_rms:.3g} times the noise model's "
                       f"(more than {max_residual_rms})", q)
    if not ratio <= max_eigen_ratio:
        return _no_fix(f"degenerate geometry: the two smallest eigenvalues are nearly equal (ratio {ratio:.3g} > "
                       f"{max_eigen_ratio}), the E-vectors do not pin the sun down", q)
    if not sigma_deg <= max_sigma_deg:
        return _no_fix(f"too uncertain: sun direction sigma {sigma_deg:.3g} deg > {max_sigma_deg} deg", q)

    # sign: toward the prior, else toward the mean view direction of the valid rays
    if prior is None:  # the sum of the valid candidates' rays, by np.take and a dot (faster than rays[valid])
        vi = np.flatnonzero(valid)
        ref = np.ones(vi.size) @ np.take(rays, vi, axis=0)
    else:
        ref = prior
    if s @ ref < 0:
        s = -s
    return SunFix(True, None, s, cov, prior is None, q)
