"""Mirror normals from one exposure of unpolarized light (thesis section 4.2.2, step 1):
per pixel, the normal's zenith angle from the reflected DoP and its azimuth from the reflected
AoP, with first-order standard deviations from the sensor noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.inverse import StokesImage
from polnav.camera.polarizer import analyzer_matrix
from polnav.errors import PolnavError
from polnav.geometry import wrap_angle
from polnav.optics.fresnel import ALUMINIUM_INDEX
from polnav.optics.unpolarized import incidence_from_unpolarized_dop, unpolarized_reflection_dop

__all__ = ["MirrorNormals", "estimate_mirror_normals", "unpolarized_dop_slope"]


@dataclass(frozen=True)
class MirrorNormals:
    """Per-sample mirror normals measured from unpolarized light, flat ``(N,)`` arrays over the
    samples kept: pixel coordinates ``u``, ``v``; the reflected degree of polarization ``dop``
    (debiased for the noise, see :func:`estimate_mirror_normals`) and its first-order standard
    deviation ``dop_sigma``; the normal's zenith angle ``theta`` (radians, = the incidence angle,
    from ``dop``; NaN where ``dop`` lies above the largest DoP the mirror can give) and azimuth
    ``psi`` (radians, the direction of the pixel from the mirror axis in the image: from image
    +x toward +y, in ``(-pi, pi]``); their first-order standard deviations ``theta_sigma``
    (infinite where ``dop`` is 0: the DoP is flat there) and ``psi_sigma``; and ``centre_px``,
    the centre used to resolve the 180 deg ambiguity of ``psi`` and to set the noise's
    reference direction; ``psi_noise`` the AoP's standard deviation times the DoP
    (``psi_sigma = psi_noise / dop``), which :func:`fit_mirror` divides by the model's DoP."""

    u: NDArray[np.float64]
    v: NDArray[np.float64]
    dop: NDArray[np.float64]
    dop_sigma: NDArray[np.float64]
    theta: NDArray[np.float64]
    psi: NDArray[np.float64]
    theta_sigma: NDArray[np.float64]
    psi_sigma: NDArray[np.float64]
    psi_noise: NDArray[np.float64]
    centre_px: tuple[float, float]

    @property
    def weights(self) -> NDArray[np.float64]:
        """``(N, 2)``: ``(1 / theta_sigma, 1 / psi_sigma)``, inverse standard deviations."""
        with np.errstate(divide="ignore"):
            return np.stack([1.0 / self.theta_sigma, 1.0 / self.psi_sigma], axis=-1)


def estimate_mirror_normals(image: StokesImage, index: complex = ALUMINIUM_INDEX,
                            centre_px: ArrayLike | None = None) -> MirrorNormals:
    """Per-sample mirror normals from a :class:`~polnav.camera.inverse.StokesImage` of
    unpolarized light holding the *raw reflected* Stokes in the image frame
    (``stokes_image(camera, frames, calibrate=False)``; a calibrated image is refused).

    The noise: ``C`` (the Stokes covariance of each sample from the sensor noise) is split along
    and across the direction the polarization must have, s, at ``psi_c + 90 deg`` with
    ``psi_c`` the pixel's direction from ``centre_px`` (an estimate of the image of the mirror
    axis; default: the intensity-weighted centroid of the valid samples): ``C_par``, ``C_perp``.
    Taking the direction from the geometry rather than from the measured AoP keeps the weights
    independent of the noise they weigh (with the 0/45/90 stack's unequal S1 and S2 noise, a
    measured direction biases both the DoP and the fit).

    * The reflected DoP: ``P = sqrt(S1^2 + S2^2)`` is debiased to second order,
      ``dop = sqrt(max(P^2 - C_perp, 0)) / S0`` (the plain ``P`` is biased up by
      ``C_perp / (2 P)``); ``dop_sigma = sqrt(C_par - 2 dop C_0par + dop^2 C_00) / S0`` (first
      order). ``theta =`` :func:`~polnav.optics.unpolarized.incidence_from_unpolarized_dop`
      ``(dop, index)``, on the branch below the DoP's maximum (aluminium: 79.8 deg), and
      ``theta_sigma = dop_sigma / (dU / dtheta)``.
    * The reflected AoP is along s, ``psi + 90 deg`` modulo 180: ``psi = AoP - 90 deg``, on the
      side of ``centre_px`` where the pixel lies; ``psi_noise = sqrt(C_perp) / (2 S0)``.

    Every valid sample with a finite DoP is kept (a selection on the measured DoP would bias the
    fit): :func:`fit_mirror` selects by the DoP its model predicts.
    """
    if not isinstance(image, StokesImage):
        raise PolnavError(f"expected a StokesImage, got {type(image).__name__}")
    if image.transfer_inv is not None:
        raise PolnavError(
            "estimate_mirror_normals needs the raw reflected Stokes of the image, not calibrated incident "
            "ones: make the image with stokes_image(camera, frames, calibrate=False)"
        )
    if centre_px is None:
        w = np.where(image.valid & np.isfinite(image.stokes[..., 0]), image.stokes[..., 0], 0.0)
        tot = w.sum()
        if not tot > 0:
            raise PolnavError("cannot estimate the mirror centre: the image has no valid bright sample")
        centre = (float((w * image.u).sum() / tot), float((w * image.v).sum() / tot))
    else:
        c = np.asarray(centre_px, dtype=np.float64)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise PolnavError(f"centre_px must be two finite pixel coordinates [cx, cy], got {centre_px!r}")
        centre = (float(c[0]), float(c[1]))

    S = image.stokes
    C = _stokes_covariance(image)
    s0, s1, s2 = S[..., 0], S[..., 1], S[..., 2]
    uu = np.broadcast_to(np.asarray(image.u, dtype=np.float64), s0.shape)
    vv = np.broadcast_to(np.asarray(image.v, dtype=np.float64), s0.shape)
    side = np.arctan2(vv - centre[1], uu - centre[0])
    c2, s2a = np.cos(2 * side + np.pi), np.sin(2 * side + np.pi)  # the s direction, psi_c + 90 deg
    c_par = C[..., 1, 1] * c2 * c2 + 2.0 * C[..., 1, 2] * c2 * s2a + C[..., 2, 2] * s2a * s2a
    c_perp = C[..., 1, 1] * s2a * s2a - 2.0 * C[..., 1, 2] * c2 * s2a + C[..., 2, 2] * c2 * c2
    c_0par = C[..., 0, 1] * c2 + C[..., 0, 2] * s2a
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.sqrt(np.maximum(s1 * s1 + s2 * s2 - c_perp, 0.0)) / s0
        var_p = (c_par - 2.0 * p * c_0par + p * p * C[..., 0, 0]) / (s0 * s0)
        psi_noise = np.sqrt(c_perp) / (2.0 * s0)
    keep = (image.valid & np.isfinite(p) & np.isfinite(var_p) & (var_p > 0) & (s0 > 0)
            & np.isfinite(psi_noise) & (psi_noise > 0))
    if not keep.any():
        raise PolnavError("no sample of the image has a usable reflected DoP (is the image the raw reflected "
                          "one, and the mirror in the camera's field of view?)")
    u, v = uu[keep], vv[keep]
    pk = p[keep]
    sig_p = np.sqrt(var_p[keep])
    theta = incidence_from_unpolarized_dop(pk, index)  # NaN above the branch's maximum
    slope = unpolarized_dop_slope(index, theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        theta_sigma = np.where(slope > 0, sig_p / slope, np.inf)
        psi_sigma = np.where(pk > 0, psi_noise[keep] / pk, np.inf)
    psi0 = np.mod(image.aop[keep] - np.pi / 2, np.pi)  # modulo 180 deg
    sk = side[keep]
    # psi in (-pi, pi]: the geometry wrap mirrored
    psi = -wrap_angle(-np.where(np.abs(wrap_angle(psi0 - sk)) <= np.pi / 2, psi0, psi0 - np.pi))
    return MirrorNormals(u, v, pk, sig_p, theta, psi, theta_sigma, psi_sigma, psi_noise[keep], centre)


def unpolarized_dop_slope(index: complex, theta: NDArray) -> NDArray:
    """``dU/dtheta`` of the unpolarized reflection DoP (central differences, one-sided at 0)."""
    h = 1e-6
    lo = np.maximum(theta - h, 0.0)
    hi = np.minimum(theta + h, np.pi / 2)
    with np.errstate(invalid="ignore"):
        return (unpolarized_reflection_dop(index, hi) - unpolarized_reflection_dop(index, lo)) / (hi - lo)


def _stokes_covariance(image: StokesImage) -> NDArray[np.float64]:
    """``(h, w, 3, 3)`` first-order covariance of the (uncalibrated) Stokes of each sample, from
    the intensity noise, as :meth:`StokesImage.aop_sigma` computes it."""
    M = np.linalg.pinv(analyzer_matrix(image.angles_rad, image.extinction_ratio))
    vp = image.var_pattern
    iv = (np.asarray(image.v).astype(np.intp) % vp.shape[0], np.asarray(image.u).astype(np.intp) % vp.shape[1])
    var = image.sigma_dn[..., None] ** 2 * vp[iv]
    return np.einsum("ik,...k,jk->...ij", M, var, M)
