"""The thesis' compass and attitude algorithms (Shabayek 2012, ch. 5, algorithms 5.6 to 5.13),
reconstructed from a description of them: the structure (which pixels, which fit, which
minimizer) follows that description; every detail it leaves open is our choice and is marked
"our choice" below and in the docstrings.

All of them work on the thesis' angle of polarization ``alpha`` (eq. 3.1/3.2,
:func:`polnav.sky.rayleigh.thesis_aop`): the AoP of a sky point in its local frame ``(R, B)``
(:func:`polnav.sky.rayleigh.thesis_local_frame`: ``R`` horizontal toward increasing azimuth,
``B`` toward the zenith), 0 on the solar-antisolar meridian. :func:`captured_alpha` turns a
:class:`~polnav.camera.inverse.StokesImage` (measured E-vectors and rays in the camera frame)
and the camera's orientation ``R_ned_camera`` (camera vectors to NED, or to any level frame
whose x axis the caller chooses, e.g. a ground vehicle's level body frame when its yaw is
unknown) into that ``alpha`` and the sky point's zenith angle and azimuth
(:mod:`sims.thesis.alpha`); :mod:`sims.thesis.sun` holds 5.6 to 5.8, :mod:`sims.thesis.attitude`
5.9 to 5.13, :mod:`sims.thesis.camera` the simulated camera of the reproductions.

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
(:func:`polnav.geometry.wrap_axial`). Angles are radians unless named ``_deg``; azimuths
are from north (the level frame's x) toward east (its y), as docs/conventions.md, except the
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

from sims.thesis.alpha import (
    CONTOUR_TOL_DEG,
    CapturedAlpha,
    MAX_RMS_RESIDUAL_DEG,
    MIN_PATTERN_PIXELS,
    MIN_USABLE_DOP,
    N_STARTS,
    PATTERN_MIN_DOP,
    azimuth_from_thesis_deg,
    captured_alpha,
    local_frame_aop,
    thesis_azimuth_deg,
)
from sims.thesis.sun import (
    MERIDIAN_ALPHA_DEG,
    MIN_CORRELATION,
    MIN_MERIDIAN_PIXELS,
    MIN_SIDE_DOP_DIFFERENCE,
    MeridianFix,
    RANSAC_HYPOTHESES,
    RANSAC_REFINE,
    RANSAC_SCORE_POINTS,
    RANSAC_THRESHOLD_RAD,
    ZenithFix,
    solar_azimuth_from_meridian,
    solar_zenith_from_contours,
    solar_zenith_from_pattern,
)
from sims.thesis.attitude import (
    AttitudeFix,
    GRID_PIXELS,
    YawFix,
    attitude_from_pattern,
    yaw_from_azimuth,
    yaw_from_pattern,
)
from sims.thesis.camera import (
    thesis_simulation_camera,
)

__all__ = [
    "AttitudeFix",
    "CONTOUR_TOL_DEG",
    "CapturedAlpha",
    "GRID_PIXELS",
    "MAX_RMS_RESIDUAL_DEG",
    "MERIDIAN_ALPHA_DEG",
    "MIN_CORRELATION",
    "MIN_MERIDIAN_PIXELS",
    "MIN_PATTERN_PIXELS",
    "MIN_SIDE_DOP_DIFFERENCE",
    "MIN_USABLE_DOP",
    "MeridianFix",
    "N_STARTS",
    "PATTERN_MIN_DOP",
    "RANSAC_HYPOTHESES",
    "RANSAC_REFINE",
    "RANSAC_SCORE_POINTS",
    "RANSAC_THRESHOLD_RAD",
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
