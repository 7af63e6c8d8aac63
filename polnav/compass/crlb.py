"""Cramer-Rao bounds of the sun direction and of heading for a camera, a sky, an attitude and
the sensor's noise: the smallest covariance an unbiased estimator of the sun from the image's
angles of polarization can reach, to judge :func:`~polnav.compass.sun_vector.estimate_sun_vector`
against and to size a camera before flying it.

Model (the estimator's, so the bound is the one it should reach):

* **Expected image.** The frames are rendered noise-free (``NoiseSpec("none")``) at the
  exposure (the scene's auto exposure unless given) and demosaiced with ``method``: that gives
  the samples, their rays, axes and the validity mask exactly as the estimator sees them
  (field of view, saturation, dark). The samples' Stokes are then replaced by the **expected**
  Stokes, computed directly: :func:`~polnav.camera.render.scene_stokes` at the sample rays times
  ``exposure * gain`` (DN above black), mapped through the mirror's calibration inverse for a
  catadioptric camera -- so neither quantization nor the DoFP superpixel's four-ray gradient
  bias enters the expected values. The raw-pixel noise ``sigma_dn`` is the sensor's
  :meth:`~polnav.camera.sensor.SensorModel.dn_noise_sigma` at the expected mean channel signal.
* **Noise.** Per sample the first-order AoP sigma ``sigma_i`` of
  :meth:`~polnav.camera.inverse.StokesImage.aop_sigma` at the expected signal (shot, read and
  quantization noise through the Stokes estimator; the reduced variance of interpolated
  channels).
* **Samples.** The estimator's usable-sample rules: valid, expected S0 > 0, finite, expected
  DoP >= ``min_dop`` and ``0 < sigma_i <= max_aop_sigma_deg``, on
  :meth:`~polnav.camera.inverse.StokesImage.independent_samples` for interpolated images (every
  third row and column, whose noise is independent). No thinning: when the estimator thins a
  huge image to ``max_pixels`` its covariance is larger than this bound by about
  ``n_usable / n_used``. The estimator's outlier rejection is not modelled (a clear sky has none).
* **Fisher information.** The model AoP of sample ``i`` is the angle, about its ray ``d_i``,
  of the Rayleigh E-vector ``E_i(s) ~ s x d_i`` in the sample's axes frame. Turning ``s`` by
  ``ds`` (on its tangent plane) turns ``E_i`` about ``d_i`` by
  ``d alpha_i = -(E_i . ds) / |s x d_i|`` (from ``(d x E) . (ds x d) = -E . ds`` for unit
  ``d`` perpendicular to ``E``), independent of the axes frame. So
  ``g_i = -B^T E_i / |s x d_i|`` on the tangent basis ``B`` of the true ``s``, which is the
  estimator's residual Jacobian ``J`` at the truth, and
  ``F = sum_i g_i g_i^T / sigma_i^2``; the bound is ``B F^-1 B^T`` (rank 2, radians^2).

It is the bound for estimators that use the **AoP only**, as the estimator does: the DoP
pattern and the luminance (which also depend on the sun) carry further information left out
here; and it is first order (the AoP's Gaussian approximation, good once
``sigma_i`` is small, which the ``max_aop_sigma_deg`` rule enforces).

It bounds the **variance of unbiased** estimators; a bias that does not average down over
samples (docs/compass.md) is outside it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from polnav.camera.camera import Camera, apply_per_sample
from polnav.camera.inverse import DEMOSAIC_METHODS, StokesImage, stokes_image
from polnav.camera.polarizer import analyzer_intensity
from polnav.camera.render import (
    NoiseSpec,
    Scene,
    auto_exposure,
    render_frames,
    render_intensities,
    scene_stokes,
)
from polnav.compass.heading import heading_from_sun
from polnav.errors import PolnavError
from polnav.geometry import tangent_basis

__all__ = ["expected_stokes_image", "heading_crlb", "sun_crlb"]


def _check(camera: Camera, scene: Scene, method: str) -> None:
    if not isinstance(camera, Camera):
        raise PolnavError(f"camera must be a Camera, got {type(camera).__name__}")
    if not isinstance(scene, Scene):
        raise PolnavError(f"scene must be a Scene, got {type(scene).__name__}")
    if method not in DEMOSAIC_METHODS:
        raise PolnavError(f"method must be one of {DEMOSAIC_METHODS}, got {method!r}")


def _positive(name: str, x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not (np.isfinite(x) and x > 0):
        raise PolnavError(f"{name} must be a positive finite number, got {x!r}")
    return float(x)


def expected_stokes_image(camera: Camera, scene: Scene, *, method: str = "interpolate",
                          exposure_e_per_unit: float | None = None) -> tuple[StokesImage, float]:
    """The noise-free **expected** :class:`~polnav.camera.inverse.StokesImage` of the scene and
    the exposure used (electrons per radiance unit; the scene's auto exposure when None).

    Samples, rays, axes (camera frame) and validity come from a noise-free render demosaiced
    with ``method`` (DoFP only); Stokes (image frame, DN above black) are
    :func:`~polnav.camera.render.scene_stokes` at the sample rays times ``exposure * gain``
    (through the calibration inverse for a mirror), and ``sigma_dn`` the sensor's noise at the
    expected mean channel signal. Raises :class:`~polnav.errors.PolnavError` for bad input."""
    _check(camera, scene, method)
    if exposure_e_per_unit is None:
        k = auto_exposure(camera, render_intensities(camera, scene))
    else:
        k = _positive("exposure_e_per_unit", exposure_e_per_unit)
    frames = render_frames(camera, scene, NoiseSpec("none"), exposure_e_per_unit=k).frames
    img = stokes_image(camera, frames, method)
    sensor = camera.sensor
    s_img = scene_stokes(camera, scene, img.rays, img.axes) * (k * sensor.gain_dn_per_e)
    mean_channel = np.mean(analyzer_intensity(s_img[..., None, :], img.angles_rad, sensor.extinction_ratio), axis=-1)
    stokes = s_img if img.transfer_inv is None else apply_per_sample(img.transfer_inv, s_img)
    return replace(img, stokes=stokes, sigma_dn=sensor.dn_noise_sigma(mean_channel)), k


def sun_crlb(camera: Camera, scene: Scene, *, method: str = "interpolate",
             exposure_e_per_unit: float | None = None, min_dop: float = 0.05,
             max_aop_sigma_deg: float = 10.0) -> tuple[NDArray[np.float64], dict]:
    """Cramer-Rao bound of the sun direction in the **camera frame** (OpenCV) from the AoP of
    the camera's image of ``scene``: ``(cov_camera, info)``.

    ``cov_camera`` (3, 3), radians^2, rank 2, in the tangent plane of the true camera-frame sun
    ``R_body_camera^T R_nb^T sun_ned``. ``method``: DoFP demosaicing, ``"interpolate"`` (the
    estimator's recommended input; independent samples only) or ``"superpixel"``.
    ``exposure_e_per_unit``: electrons per radiance unit (None: the scene's auto exposure, as
    :func:`~polnav.camera.render.render_frames` uses). ``min_dop`` and ``max_aop_sigma_deg``:
    the estimator's usable-sample rules (same defaults). See the module docstring for the model.

    ``info``: ``sun_camera`` (the true sun, camera frame), ``exposure_e_per_unit``,
    ``n_valid`` (valid independent samples), ``n_used`` (usable ones in the bound),
    ``sigma_deg`` (the larger standard deviation, degrees), ``rms_deg`` (``sqrt(trace)``, the
    bound on the RMS angular error, degrees), ``fisher`` (2, 2) and ``basis`` (3, 2), the
    tangent basis it is written on. Raises :class:`~polnav.errors.PolnavError` for bad input or
    when fewer than 3 samples are usable, or the geometry gives no information in some direction
    (singular Fisher information)."""
    if isinstance(min_dop, bool) or not isinstance(min_dop, (int, float, np.integer, np.floating)) \
            or not 0.0 <= min_dop < 1.0:
        raise PolnavError(f"min_dop must be a number in [0, 1), got {min_dop!r}")
    max_sig = np.deg2rad(_positive("max_aop_sigma_deg", max_aop_sigma_deg))
    img, k = expected_stokes_image(camera, scene, method=method, exposure_e_per_unit=exposure_e_per_unit)
    img = img.independent_samples()
    valid = img.valid.reshape(-1) & (img.stokes.reshape(-1, 3)[:, 0] > 0)
    sub = img.take(np.flatnonzero(valid))
    with np.errstate(invalid="ignore", divide="ignore"):
        sig = sub.aop_sigma()
        dop = sub.dop
    ok = (np.all(np.isfinite(sub.rays), -1) & np.all(np.isfinite(sub.stokes), -1) & (dop >= min_dop)
          & np.isfinite(sig) & (sig > 0) & (sig <= max_sig))
    n_used = int(ok.sum())
    if n_used < 3:
        raise PolnavError(f"no Cramer-Rao bound: only {n_used} usable samples (valid, DoP >= {min_dop}, "
                          f"AoP sigma <= {max_aop_sigma_deg} deg)")
    s = camera.R_body_camera.T @ scene.R_nb.T @ scene.sun_ned
    d = sub.rays[ok]
    E = np.cross(s, d)
    sin_g = np.linalg.norm(E, axis=1)  # |s x d|, > 0 since DoP >= min_dop > 0 away from the sun
    E /= sin_g[:, None]
    B = tangent_basis(s)
    g = -(E @ B) / sin_g[:, None]  # d alpha_i / d x, x on the tangent basis
    w = 1.0 / sig[ok] ** 2
    F = (g * w[:, None]).T @ g
    if not np.all(np.isfinite(F)) or np.linalg.cond(F) > 1e12:
        raise PolnavError("no Cramer-Rao bound: the Fisher information is singular (degenerate geometry)")
    cov2 = np.linalg.inv(F)
    cov = B @ cov2 @ B.T
    cov = 0.5 * (cov + cov.T)
    info = {
        "sun_camera": s, "exposure_e_per_unit": k, "n_valid": int(valid.sum()), "n_used": n_used,
        "sigma_deg": float(np.rad2deg(np.sqrt(np.max(np.linalg.eigvalsh(cov2))))),
        "rms_deg": float(np.rad2deg(np.sqrt(np.trace(cov2)))), "fisher": F, "basis": B,
    }
    return cov, info


def heading_crlb(camera: Camera, scene: Scene, roll_rad: float, pitch_rad: float, **kw) -> float:
    """Cramer-Rao bound (standard deviation, radians) of the heading (the body's ZYX yaw, from
    north toward east) computed from the sun: :func:`sun_crlb` (``**kw`` passed on) rotated to
    the body (FRD) and propagated through
    :func:`~polnav.compass.heading.heading_from_sun`'s Jacobian at ``roll_rad`` and
    ``pitch_rad`` (the levelling; pass the scene's attitude's roll and pitch, taken as exact).
    ``inf`` when heading is unobservable (sun at the zenith) or it is night."""
    for name, x in (("roll_rad", roll_rad), ("pitch_rad", pitch_rad)):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not np.isfinite(x):
            raise PolnavError(f"{name} must be a finite number, got {x!r}")
    cov, info = sun_crlb(camera, scene, **kw)
    R = camera.R_body_camera
    fix = heading_from_sun(R @ info["sun_camera"], scene.sun_ned, float(roll_rad), float(pitch_rad),
                           cov_body=R @ cov @ R.T, roll_pitch_cov=np.zeros((2, 2)))
    return fix.sigma_rad if fix.valid else float("inf")
