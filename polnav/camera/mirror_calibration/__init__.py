"""Mirror calibration from unpolarized light (thesis section 4.2.2, step 1): the shape and
placement of a catadioptric camera's mirror from one exposure of the sensor inside a sheet of
paper.

Unpolarized light reflected at incidence ``theta`` leaves polarized along the s direction with
the degree of polarization ``(R_s - R_p)/(R_s + R_p)``
(:func:`polnav.optics.unpolarized.unpolarized_reflection_dop`). Seen by the telecentric camera, the
incidence is the mirror normal's zenith angle and s is the tangential direction, at
``psi + 90 deg`` in the image (:mod:`polnav.camera.catadioptric`). So, per pixel,

1. :func:`~polnav.camera.mirror_calibration.normals.estimate_mirror_normals`: ``theta`` from the reflected DoP
   (:func:`~polnav.optics.unpolarized.incidence_from_unpolarized_dop`) and ``psi`` from the
   reflected AoP, with first-order standard deviations from the sensor noise;
2. :func:`~polnav.camera.mirror_calibration.fit.fit_mirror` / ``fit_mirror_normals``: least squares
   (``scipy.optimize.least_squares``) of the mirror's centre ``(cx, cy)`` and shape parameters
   to those normals. Given the DoP and its noise (:func:`fit_mirror_normals` passes them) the
   residuals are taken on the DoP itself, with weights and sample selection from the model held
   fixed within each pass: the estimate is then unbiased at the level of its own noise (fitting
   the per-pixel angles with their measured sigmas is biased by many sigmas on a large mirror).

**Raw Stokes.** Step 1 needs the reflected Stokes as the camera measures them, in the image
frame: ``stokes_image(camera, frames, calibrate=False)``, with ``camera`` built from the best
prior description of the sensor (its field-of-view mask selects the samples used).

**Scale.** The normal field of a mirror seen orthographically does not change when the mirror
and the pixel scale grow together, so a fit determines one length per shape in pixels (e.g.
``R_m / pixel_scale_m`` for a sphere): by default ``pixel_scale_m`` (the telecentric lens'
magnification) is held fixed, and so is ``R_m`` (the rim, measured mechanically) for the shapes
with a second parameter. :func:`fit_mirror` refuses a set of free parameters the normals cannot
separate.
"""

from polnav.camera.mirror_calibration.fit import DEFAULT_FREE, MirrorFit, fit_mirror, fit_mirror_normals
from polnav.camera.mirror_calibration.normals import MirrorNormals, estimate_mirror_normals

__all__ = ["DEFAULT_FREE", "MirrorFit", "MirrorNormals", "estimate_mirror_normals", "fit_mirror", "fit_mirror_normals"]
