"""Inverse model: raw frames to Stokes, AoP and DoP images with their rays and validity.

DoFP frames are demosaiced either by 2x2 superpixels (one Stokes vector per cell, at the cell
centre) or by bilinear interpolation of each channel (one per pixel); stacks give one per
pixel. :func:`stokes_lattice` gives the interpolated image at every ``step``-th row and column
only, from those pixels' 3x3 neighbourhoods (what an estimator that keeps a sample budget
reads, without a pass over the whole frame). The ray map, the polarization axes and the
validity mask always match the samples.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from weakref import WeakKeyDictionary

import cv2
import numpy as np
from numpy.typing import NDArray

from polnav.camera._arrays import readonly
from polnav.camera.camera import Camera, apply_per_sample
from polnav.camera.polarizer import DofpLayout, analyzer_matrix
from polnav.camera.stokes import stokes_from_intensities
from polnav.errors import PolnavError

__all__ = [
    "DARK_SIGMAS",
    "DEMOSAIC_METHODS",
    "StokesImage",
    "e_vectors",
    "interpolation_variance_pattern",
    "stokes_image",
    "stokes_lattice",
]

DEMOSAIC_METHODS = ("superpixel", "interpolate")
#: A sample is dark when its S0 is below this many read-noise sigmas.
DARK_SIGMAS = 10.0


@dataclass(frozen=True)
class StokesImage:
    """Stokes ``(h, w, 3)`` in DN above black (image frame), with per-sample camera rays and
    polarization axes ``(h, w, 3)`` (NaN outside the FOV), pixel coordinates ``u, v``, the
    raw-pixel intensity noise ``sigma_dn`` ``(h, w)`` and the validity mask (not saturated, not
    dark, inside the FOV). ``var_pattern`` ``(2, 2, n)`` (or ``(1, 1, n)``) scales each channel's
    variance by the sample's position in the mosaic cell: 1 for a measured value, 1/2 or 1/4 for
    one interpolated from two or four neighbours (indexed by ``v % 2, u % 2``).

    For a lens the Stokes are in the image frame, which is the frame ``(axes, rays x axes)``.
    For a mirror (catadioptric camera) they are the calibrated incident Stokes in that frame,
    ``transfer_inv`` ``(h, w, 3, 3)`` the per-sample inverse that made them from the image."""

    stokes: NDArray[np.float64]
    rays: NDArray[np.float64]
    axes: NDArray[np.float64]
    u: NDArray[np.float64]
    v: NDArray[np.float64]
    sigma_dn: NDArray[np.float64]
    valid: NDArray[np.bool_]
    angles_rad: NDArray[np.float64]
    extinction_ratio: float
    var_pattern: NDArray[np.float64]
    transfer_inv: NDArray[np.float64] | None = None

    @property
    def aop(self) -> NDArray[np.float64]:
        """Image AoP, radians in [0, pi), from image +x toward +y (thesis eq. 4.15), as
        :func:`~polnav.camera.stokes.aop_dop` without computing the DoP."""
        s0, s1, s2 = self.stokes[..., 0], self.stokes[..., 1], self.stokes[..., 2]
        half = 0.5 * np.arctan2(s2, s1)  # NaN when S1 or S2 is
        aop = np.where(half < 0, half + np.pi, np.abs(half))  # np.mod(half, pi), bit for bit, faster
        aop = np.where(aop >= np.pi, 0.0, aop)  # a tiny negative plus pi rounds to pi
        return np.where(s0 > 0, aop, np.nan)

    @property
    def dop(self) -> NDArray[np.float64]:
        """Degree of linear polarization (thesis eq. 4.16), as :func:`~polnav.camera.stokes.aop_dop`
        (NaN where ``S0 <= 0`` or a component is NaN) without computing the AoP."""
        s0, s1, s2 = self.stokes[..., 0], self.stokes[..., 1], self.stokes[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            dop = np.sqrt(s1 * s1 + s2 * s2) / s0  # np.hypot to rounding (DN do not overflow), 10 x faster
        return np.where((s0 > 0) & ~np.isnan(s1) & ~np.isnan(s2), dop, np.nan)

    def aop_sigma(self) -> NDArray[np.float64]:
        """First-order AoP standard deviation (radians) of each sample from the intensity noise:
        ``Cov(S) = M diag(var_i) M^T`` with ``M`` the Stokes estimator, then
        ``var(AoP) = (C11 sin^2 2a - 2 C12 sin 2a cos 2a + C22 cos^2 2a) / (4 P^2)``,
        ``P = sqrt(S1^2 + S2^2)`` measured. Interpolated samples count their channels' reduced
        variance (the correlation between neighbouring samples is not represented)."""
        M = _stokes_estimator(tuple(np.asarray(self.angles_rad, dtype=np.float64).tolist()), self.extinction_ratio)
        rows, cols, n = self.var_pattern.shape
        # the mosaic cell (v % rows, u % cols); rows and cols are 1 or 2, for which & is % (faster)
        cell = (self.v.astype(np.intp) & (rows - 1)) * cols + (self.u.astype(np.intp) & (cols - 1))
        if self.transfer_inv is None:  # per mosaic cell sum_k pattern_k (M1k^2, M2k^2, M1k M2k); sigma^2 later
            table = self.var_pattern.reshape(rows * cols, n) @ np.stack([M[1] * M[1], M[2] * M[2], M[1] * M[2]], -1)
            c11, c22, c12 = (np.take(table[:, i], cell) for i in range(3))
            scale = self.sigma_dn
        else:  # Cov = (T^-1 M) diag(var) (T^-1 M)^T, rows 1 and 2
            var = self.sigma_dn[..., None] ** 2 * self.var_pattern.reshape(rows * cols, n)[cell]
            G = self.transfer_inv[..., 1:, :] @ M
            c11 = np.einsum("...k,...k->...", G[..., 0, :] ** 2, var)
            c22 = np.einsum("...k,...k->...", G[..., 1, :] ** 2, var)
            c12 = np.einsum("...k,...k->...", G[..., 0, :] * G[..., 1, :], var)
            scale = 1.0
        s1, s2 = self.stokes[..., 1], self.stokes[..., 2]
        P2 = s1 * s1 + s2 * s2
        with np.errstate(divide="ignore", invalid="ignore"):
            # sin 2a = S2/P, cos 2a = S1/P: sqrt(g / P^2) / (2 P) with g the numerator
            return scale * np.sqrt(c11 * s2 * s2 - 2.0 * c12 * s1 * s2 + c22 * s1 * s1) / (2.0 * P2)

    @property
    def interpolated(self) -> bool:
        """True when the channels were bilinearly interpolated (neighbouring samples then
        share raw pixels, and their noise is correlated)."""
        return self.var_pattern.shape[:2] == (2, 2)

    def independent_samples(self) -> StokesImage:
        """The same image with ``valid`` restricted to samples whose noise is independent: for
        interpolated channels a lattice of every third row and column, whose 3x3 interpolation
        windows share no raw pixel; others (superpixels, stacks) unchanged. Estimators that
        treat samples as independent (the compass) use this to report honest covariances."""
        if not self.interpolated:
            return self
        lattice = (np.rint(self.u).astype(np.intp) % 3 == 0) & (np.rint(self.v).astype(np.intp) % 3 == 0)
        return replace(self, valid=self.valid & lattice)

    def take(self, index: NDArray[np.intp]) -> StokesImage:
        """The samples at flat ``index`` as a 1-D image (every per-sample array ``(n, ...)``), so
        the per-sample methods run on a subset only."""
        def flat(a: NDArray, tail: int) -> NDArray:
            return np.take(a.reshape((-1,) + a.shape[a.ndim - tail:]), index, axis=0)  # faster than a[index]

        return replace(self, stokes=flat(self.stokes, 1), rays=flat(self.rays, 1), axes=flat(self.axes, 1),
                       u=flat(self.u, 0), v=flat(self.v, 0), sigma_dn=flat(self.sigma_dn, 0),
                       valid=flat(self.valid, 0),
                       transfer_inv=None if self.transfer_inv is None else flat(self.transfer_inv, 2))

    def e_vectors(self) -> NDArray[np.float64]:
        """The measured E-vector as a unit 3-vector in the camera frame (sign-free):
        ``cos(AoP) a_x + sin(AoP) (d x a_x)`` (:func:`e_vectors`)."""
        return e_vectors(self.stokes, self.rays, self.axes)


def e_vectors(stokes: NDArray, rays: NDArray, axes: NDArray) -> NDArray[np.float64]:
    """E-vectors ``(..., 3)`` (camera frame, unit, sign-free) of Stokes ``(..., 3)`` (image frame)
    seen along ``rays`` with polarization axes ``axes``: ``cos(a) a_x + sin(a) (d x a_x)``, ``a``
    the AoP in ``[0, pi)`` (:attr:`StokesImage.aop`), NaN where ``S0 <= 0``, ``a_x`` where
    ``S1 = S2 = 0``. The half angle without trigonometry (10 x faster): with ``P = |(S1, S2)|``
    and ``q = P + |S1|``, ``(cos a, sin a) = (sgn(S2) q, |S2|) / N`` for ``S1 >= 0`` and
    ``(S2, q) / N`` for ``S1 < 0``, ``N = sqrt(2 P q)`` (no cancellation in either branch). The
    result is a view of a ``(3, ...)`` stack (of a 1-D image, its transpose is contiguous)."""
    s0, s1, s2 = (stokes[..., i] for i in range(3))
    p = np.sqrt(s1 * s1 + s2 * s2)
    q = p + np.abs(s1)
    pos = s1 >= 0
    c = np.where(pos, np.copysign(q, s2), s2)
    s = np.where(pos, np.abs(s2), q)
    norm2 = 2.0 * p * q
    unpolarized = q == 0
    if unpolarized.any():  # AoP 0
        c[unpolarized], norm2[unpolarized] = 1.0, 1.0
    with np.errstate(divide="ignore"):
        r = np.where(s0 > 0, 1.0 / np.sqrt(norm2), np.nan)
    c *= r
    s *= r
    x0, x1, x2 = (axes[..., i] for i in range(3))
    d0, d1, d2 = (rays[..., i] for i in range(3))
    E = np.stack([c * x0 + s * (d1 * x2 - d2 * x1), c * x1 + s * (d2 * x0 - d0 * x2),
                  c * x2 + s * (d0 * x1 - d1 * x0)])  # by component: faster than np.cross
    return np.moveaxis(E, 0, -1)


def _check_frames(camera: Camera, frames: list[NDArray]) -> list[NDArray]:
    want = 1 if camera.is_dofp else camera.layout.n_channels
    if not isinstance(frames, (list, tuple)):
        raise PolnavError(f"frames must be a list of {want} raw frame array(s), got {type(frames).__name__}")
    if len(frames) != want:
        raise PolnavError(f"this camera takes {want} frame(s) per exposure, got {len(frames)}")
    dtype = camera.sensor.dtype
    for f in frames:
        if not isinstance(f, np.ndarray):
            raise PolnavError(f"a raw frame is a numpy array, got {type(f).__name__}")
        if f.shape != (camera.height, camera.width):
            raise PolnavError(f"frame is {f.shape[1]}x{f.shape[0]}, the camera is {camera.width}x{camera.height}")
        if f.dtype != dtype:
            raise PolnavError(f"frame dtype {f.dtype} does not match the camera's {camera.spec.bit_depth}-bit {dtype}")
    return frames


def stokes_image(camera: Camera, frames: list[NDArray], method: str = "superpixel",
                 calibrate: bool = True) -> StokesImage:
    """Raw frame(s) -> :class:`StokesImage` (eq. 4.18/4.19 or the four-angle formulas, via
    :func:`~polnav.camera.stokes.stokes_from_intensities`). ``method`` applies to DoFP only.

    ``calibrate=False`` skips the lens' Stokes-transfer inverse: for a mirror the result then
    holds the raw reflected Stokes in the image frame (``transfer_inv`` None, validity not
    restricted to the well-conditioned pixels), as the mirror calibration needs
    (:func:`polnav.camera.mirror_calibration.estimate_mirror_normals`); its ``aop`` is then the
    image AoP of the reflected light, and ``rays``, ``axes`` and ``e_vectors()`` (which describe
    the incident side) do not apply to its Stokes. No effect for a lens."""
    if method not in DEMOSAIC_METHODS:
        raise PolnavError(f"demosaicing method must be one of {DEMOSAIC_METHODS}, got {method!r}")
    frames = _check_frames(camera, frames)
    sensor, layout = camera.sensor, camera.layout
    fov = np.isfinite(camera.pixel_rays[..., 0]).astype(np.uint8)
    var_pattern = np.ones((1, 1, layout.n_channels))
    if camera.is_dofp and method == "superpixel":
        raw = frames[0]
        channels = sensor.to_signal(layout.split_superpixels(raw))
        sat = layout.split_superpixels(sensor.saturated(raw).view(np.uint8)).any(-1)
        inside = layout.split_superpixels(fov).all(-1)
        rays, axes = camera.superpixel_rays, camera.superpixel_axes
        u, v = layout.superpixel_centers(camera.height, camera.width)
    else:
        if camera.is_dofp:
            raw = frames[0]
            channels = layout.interpolate(sensor.to_signal(raw))
            kernel = np.ones((3, 3), np.uint8)
            sat = cv2.dilate(sensor.saturated(raw).astype(np.uint8), kernel).astype(bool)
            inside = cv2.erode(fov, kernel, borderType=cv2.BORDER_REPLICATE).astype(bool)
            var_pattern = interpolation_variance_pattern(layout)
        else:
            channels = layout.stack([sensor.to_signal(f) for f in frames])
            sat = np.any([sensor.saturated(f) for f in frames], axis=0)
            inside = fov.astype(bool)
        rays, axes = camera.pixel_rays, camera.pixel_axes
        u, v = camera.lens.grid_pixels()
    stokes = stokes_from_intensities(channels, layout.angles_rad, extinction_ratio=sensor.extinction_ratio)
    superpixel = camera.is_dofp and method == "superpixel"
    calibration = camera.sample_transfer_inverse(superpixel) if calibrate else None
    transfer_inv = None
    if calibration is not None:  # a mirror: image Stokes back to the incident ones
        transfer_inv, conditioned = calibration
        stokes = camera.calibrate_stokes(stokes, superpixel, overwrite=True)
        inside = inside & conditioned
    sigma = sensor.dn_noise_sigma(np.mean(channels, axis=-1))
    dark = stokes[..., 0] < DARK_SIGMAS * sensor.dn_noise_sigma(0.0)
    valid = inside & ~sat & ~dark
    return StokesImage(stokes, rays, axes, u, v, sigma, valid, layout.angles_rad, sensor.extinction_ratio,
                       var_pattern, transfer_inv)


@dataclass(frozen=True)
class _LatticeMaps:
    """A camera's fixed maps at the pixels ``(u, v) = step (j, i)`` (read-only): pixel
    coordinates, rays and axes, ``inside`` (DoFP: the pixel's whole 3x3 neighbourhood in the
    FOV, as the interpolated image's eroded mask; stacks: the pixel), and the lens' Stokes-transfer
    inverse there with its well-conditioned mask (None for a lens without one)."""

    u: NDArray[np.float64]
    v: NDArray[np.float64]
    rays: NDArray[np.float64]
    axes: NDArray[np.float64]
    inside: NDArray[np.bool_]
    transfer: tuple[NDArray[np.float64], NDArray[np.bool_]] | None


#: Per camera, per step: its :class:`_LatticeMaps` (computed once; the camera's own caches hold
#: full-frame maps, which a lattice does not need).
_LATTICES: WeakKeyDictionary[Camera, dict[int, _LatticeMaps]] = WeakKeyDictionary()


def _lattice_maps(camera: Camera, step: int) -> _LatticeMaps:
    maps = _LATTICES.setdefault(camera, {})
    if step not in maps:
        lens = camera.lens
        u, v = lens.grid_pixels(step)
        rays = lens.rays_at(u, v)
        inside = np.isfinite(rays[..., 0])
        if camera.is_dofp:  # the neighbours clamped into the frame, as BORDER_REPLICATE erodes
            for dv in (-1, 0, 1):
                for du in (-1, 0, 1):
                    if du or dv:
                        nb = lens.rays_at(np.clip(u + du, 0, camera.width - 1), np.clip(v + dv, 0, camera.height - 1))
                        inside &= np.isfinite(nb[..., 0])
        # a mirror's Stokes-transfer inverse (a lens has none: asked of one ray, as the camera's
        # full-frame maps would cost a full-frame ray map)
        has_transfer = lens.stokes_transfer_inverse(np.array([[0.0, 0.0, 1.0]])) is not None
        transfer = camera.sample_transfer_inverse(False) if has_transfer else None
        if transfer is not None:  # a planar (3, 3, h', w') copy of the lattice's matrices
            T = np.moveaxis(np.ascontiguousarray(np.moveaxis(transfer[0][::step, ::step], (-2, -1), (0, 1))), (0, 1),
                            (-2, -1))
            transfer = (readonly(T), readonly(transfer[1][::step, ::step].copy()))
        maps[step] = _LatticeMaps(readonly(u), readonly(v), readonly(rays), readonly(lens.polarization_axes(rays)),
                                  readonly(inside), transfer)
    return maps[step]


def _dofp_lattice(camera: Camera, raw: NDArray, step: int) -> tuple[NDArray, NDArray, NDArray]:
    """Stokes ``(h', w', 3)`` (image frame, DN above black), the mean channel signal ``(h', w')``
    and the saturation mask (any of the 3x3 neighbours at the top code) at the lattice, by the
    bilinear demosaicing of :meth:`~polnav.camera.polarizer.DofpLayout.interpolate`: a sample's
    own channel is its value, the others the mean of the two (same row or column) or four
    (diagonal) neighbours of that channel, reflected at the border (``BORDER_REFLECT_101``); then
    ``S = M I`` with ``M`` the Stokes estimator (:func:`_stokes_estimator`, equal to
    :func:`~polnav.camera.stokes.stokes_from_intensities` to rounding). An odd step alternates
    the cell position from sample to sample: each of the four sub-lattices of step ``2 step`` has
    one, so ``S`` is there a fixed combination of the four neighbour means."""
    sensor, layout = camera.sensor, camera.layout
    h, w = raw.shape
    hs, ws = -(-h // step), -(-w // step)
    padded = cv2.copyMakeBorder(raw, 1, 1, 1, 1, cv2.BORDER_REFLECT_101)
    M = _stokes_estimator(tuple(layout.angles_rad.tolist()), sensor.extinction_ratio)
    black = float(sensor.black_level)
    stokes, mean, top = np.empty((hs, ws, 3)), np.empty((hs, ws)), np.empty((hs, ws), raw.dtype)
    saturates = raw.max() >= sensor.max_dn  # else no sample is next to a saturated pixel (a fast pass)
    n = 1 + step % 2  # sub-lattices per axis
    for pv in range(n):
        for pu in range(n):
            def at(dv: int, du: int) -> NDArray:  # raw[v + dv, u + du] on the sub-lattice (a view)
                return padded[1 + pv * step + dv : 1 + dv + h : n * step, 1 + pu * step + du : 1 + du + w : n * step]

            # the neighbour means at cell offsets (0, 0), (0, 1), (1, 0), (1, 1)
            diag = np.add(at(-1, -1), at(-1, 1), dtype=np.float64)
            diag += at(1, -1)
            diag += at(1, 1)
            roles = (at(0, 0) - black, np.add(at(0, -1), at(0, 1), dtype=np.float64) * 0.5 - black,
                     np.add(at(-1, 0), at(1, 0), dtype=np.float64) * 0.5 - black, diag * 0.25 - black)
            role = 2 * (pv ^ layout.cell_of_channel[:, 0]) + (pu ^ layout.cell_of_channel[:, 1])
            coef = np.zeros((3, 4))
            coef[:, role] = M  # coef[j, r]: the weight of role r in S_j
            part = (slice(pv, None, n), slice(pu, None, n))
            for j in range(3):
                terms = [c * x for c, x in zip(coef[j], roles) if abs(c) > 1e-12 * np.abs(coef[j]).max()]
                stokes[part + (j,)] = sum(terms[1:], terms[0])
            mean[part] = (roles[0] + roles[1] + roles[2] + roles[3]) * 0.25
            if saturates:  # the nine neighbours' largest value
                t = top[part]
                np.maximum(at(-1, -1), at(-1, 0), out=t)
                for dv, du in ((-1, 1), (0, -1), (0, 0), (0, 1), (1, -1), (1, 0), (1, 1)):
                    np.maximum(t, at(dv, du), out=t)
    return stokes, mean, sensor.saturated(top) if saturates else np.zeros((hs, ws), bool)


def stokes_lattice(camera: Camera, frames: list[NDArray], step: int, calibrate: bool = True) -> StokesImage:
    """The :class:`StokesImage` at the pixels ``(u, v) = step (j, i)`` (every ``step``-th row and
    column from the top-left pixel), ``(ceil(H / step), ceil(W / step))`` samples, computed from
    those pixels alone: for a DoFP frame the bilinear demosaicing of
    ``stokes_image(camera, frames, "interpolate", calibrate)`` at them (the same numbers to
    rounding: Stokes, ``sigma_dn``, validity, ``var_pattern``, transfer inverse), for a stack
    the stack's pixels there. Its ``u``, ``v`` are the pixels, so
    :meth:`StokesImage.independent_samples` keeps all of them when ``step`` is a multiple of 3.
    The rays, axes and validity maps are computed once per camera and step (read-only)."""
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 1:
        raise PolnavError(f"the lattice step must be a positive whole number of pixels, got {step!r}")
    step = int(step)
    frames = _check_frames(camera, frames)
    sensor, layout = camera.sensor, camera.layout
    maps = _lattice_maps(camera, step)
    if camera.is_dofp:
        stokes, mean, sat = _dofp_lattice(camera, frames[0], step)
        var_pattern = interpolation_variance_pattern(layout)
    else:
        samples = [f[::step, ::step] for f in frames]
        channels = layout.stack([sensor.to_signal(f) for f in samples])
        stokes = stokes_from_intensities(channels, layout.angles_rad, extinction_ratio=sensor.extinction_ratio)
        mean = np.mean(channels, axis=-1)
        sat = np.any([sensor.saturated(f) for f in samples], axis=0)
        var_pattern = np.ones((1, 1, layout.n_channels))
    inside, transfer_inv = maps.inside, None
    if calibrate and maps.transfer is not None:  # a mirror: image Stokes back to the incident ones
        transfer_inv, conditioned = maps.transfer
        stokes = apply_per_sample(transfer_inv, stokes)
        inside = inside & conditioned
    sigma = sensor.dn_noise_sigma(mean)
    valid = inside & ~sat & ~(stokes[..., 0] < DARK_SIGMAS * sensor.dn_noise_sigma(0.0))
    return StokesImage(stokes, maps.rays, maps.axes, maps.u, maps.v, sigma, valid, layout.angles_rad,
                       sensor.extinction_ratio, var_pattern, transfer_inv)


@lru_cache(maxsize=16)
def _stokes_estimator(angles_rad: tuple[float, ...], extinction_ratio: float) -> NDArray[np.float64]:
    """``(3, n)`` pseudo-inverse of :func:`~polnav.camera.polarizer.analyzer_matrix` (cached, read-only)."""
    M = np.linalg.pinv(analyzer_matrix(angles_rad, extinction_ratio))
    M.setflags(write=False)
    return M


def interpolation_variance_pattern(layout: DofpLayout) -> NDArray[np.float64]:
    """``(2, 2, 4)``: variance factor of each channel at each cell position after bilinear
    interpolation: 1 where measured, 1/2 from two neighbours, 1/4 from four (interior pixels)."""
    rc = np.array([[r, c] for r in (0, 1) for c in (0, 1)]).reshape(2, 2, 1, 2)
    differ = (rc != np.asarray(layout.cell_of_channel)[None, None]).sum(-1)
    return 0.5 ** differ
