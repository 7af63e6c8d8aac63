"""The thesis' catadioptric sensor (Shabayek 2012, ch. 4): a telecentric polarization camera
looking down the axis of a convex metallic mirror, which shows it the sky by reflection.

**Camera frame**: the telecentric camera's OpenCV frame (docs/conventions.md): ``x`` right in the
image, ``y`` down in the image, ``z`` along its optical axis, *down* toward the mirror. The
mirror's axis is the optical axis and its rim plane is the image plane seen orthographically:
pixel ``(u, v)`` looks straight down (``+z``) at the mirror point
``x = (u - cx) * pixel_scale_m``, ``y = (v - cy) * pixel_scale_m`` (metres; ``(cx, cy)`` =
``centre_px``, the image of the axis). There the normal is ``theta(r)`` from the axis at azimuth
``psi = atan2(y, x)`` (:mod:`polnav.optics.mirrors`, whose mirror frame is this camera frame),
and the pixel sees the sky along ``d = (sin 2theta cos psi, sin 2theta sin psi, -cos 2theta)``
(unit, toward the source): straight up (camera ``-z``) at the centre.

**Mounting**: the camera looks down, so for a level vehicle the natural mounting is
``R_body_camera`` = identity (camera ``x`` = body forward, ``y`` = right, ``z`` = down); it is
the default of ``catadioptric`` camera files and of
:func:`~polnav.camera.presets.default_catadioptric_spec`. Then the image centre sees the body's
zenith and image +x (body forward) is azimuth ``psi = 0``.

**Valid pixels** form the annulus ``occlusion_radius_px <= r_px`` (the camera sees itself at the
centre; default 5 % of the rim's radius in pixels) and ``r <= R`` (the rim): NaN rays elsewhere.

**Polarization** (docs/conventions.md, "Catadioptric"; thesis eq. 4.2 to 4.9): the light arriving from
``d`` is described in the frame ``(s, d x s)`` with ``s = (-sin psi, cos psi, 0)``
(:meth:`CatadioptricLens.polarization_axes`) the s direction of the reflection, perpendicular to
the plane of incidence (which holds the axis and the radial direction). The reflection is the
mirror's Mueller matrix in that plane (:func:`polnav.optics.mueller.linear_transfer`, incidence
``theta``, complex index ``index``), taking it to the image frame, where ``s`` is at
``psi + 90 deg`` from image +x toward image +y (:meth:`CatadioptricLens.stokes_transfer`). The
inverse (:meth:`CatadioptricLens.stokes_transfer_inverse`) is the thesis' per-pixel calibration of
section 4.2.2, with a validity mask where it is well conditioned; the renderer and
:func:`polnav.camera.inverse.stokes_image` apply both, so a
:class:`~polnav.camera.inverse.StokesImage` of this camera holds calibrated *incident* Stokes in
the frame ``(axes, rays x axes)``, like a lens' image Stokes.

**Structure of the calibration**: with ``s_in = 0`` and ``g = psi + pi/2``,
``T^-1 = [[A', B', 0], [B', A', 0], [0, 0, C']] @ R3(g)``, ``R3`` the 3x3 block of
:func:`polnav.optics.mueller.rotator` (``A' = A/(Rs Rp)``, ``B' = -B/(Rs Rp)``, ``C' = 1/C``:
functions of the incidence only). Per pixel it takes five numbers, not nine: ``A'``, ``B'``,
``C'`` and ``w = cos 2g - i sin 2g``, and the rotation of ``(t1, t2)`` is the complex product
``u1 + i u2 = w (t1 + i t2)``; then ``S0 = A' t0 + B' u1``, ``S1 = B' t0 + A' u1``,
``S2 = C' u2``. :class:`StructuredInverse` (:meth:`CatadioptricLens.stokes_transfer_inverse_structured`)
applies it, the fast path of :meth:`polnav.camera.camera.Camera.calibrate_stokes`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera._arrays import last_axis
from polnav.checks import number
from polnav.camera.lens import LensModel
from polnav.camera.structured_inverse import StructuredInverse
from polnav.errors import PolnavError
from polnav.geometry import unit
from polnav.optics import fresnel, mueller
from polnav.optics.mirrors import Mirror

__all__ = ["DEFAULT_OCCLUSION_FRACTION", "CatadioptricLens"]

#: Default radius of the camera's own reflection, as a fraction of the rim's radius in pixels.
DEFAULT_OCCLUSION_FRACTION = 0.05


class CatadioptricLens(LensModel):
    """Telecentric camera + convex mirror (module docstring: frames, valid annulus, polarization).

    ``mirror`` a :class:`~polnav.optics.mirrors.Mirror`; ``width x height`` pixels;
    ``centre_px = (cx, cy)`` the image of the mirror axis (pixels); ``pixel_scale_m`` metres on
    the rim plane per pixel (> 0); ``index`` the mirror's complex refractive index ``n + ik``
    (default aluminium, :data:`polnav.optics.fresnel.ALUMINIUM_INDEX`); ``occlusion_radius_px``
    (>= 0, below the rim's radius in pixels; default :data:`DEFAULT_OCCLUSION_FRACTION` of it).
    ``min_abs_cos_delta`` and ``max_incidence_rad``: the conditioning rule of
    :meth:`stokes_transfer_inverse` (defaults: those of
    :func:`polnav.optics.mueller.incident_from_reflected`).

    :attr:`max_theta_rad` is the largest angle of a sky direction from the upward axis
    (camera ``-z``) that the mirror shows, ``2 theta(R)``; note that it is measured from ``-z``,
    the direction the mirror looks, not from the camera's ``+z``.
    """

    def __init__(self, mirror: Mirror, width: int, height: int, centre_px: ArrayLike, pixel_scale_m: float,
                 index: complex | None = None, occlusion_radius_px: float | None = None,
                 min_abs_cos_delta: float | None = None, max_incidence_rad: float | None = None):
        super().__init__(width, height)
        if not isinstance(mirror, Mirror):
            raise PolnavError(f"mirror must be a polnav.optics.mirrors.Mirror, got {type(mirror).__name__}")
        self._mirror = mirror
        try:
            c = np.asarray(centre_px)
        except (TypeError, ValueError):
            c = None
        c = c.astype(np.float64) if c is not None and c.dtype.kind in "iuf" else None
        if c is None or c.shape != (2,) or not np.all(np.isfinite(c)):
            raise PolnavError(f"centre_px must be two finite pixel coordinates [cx, cy], got {centre_px!r}")
        self._cx, self._cy = float(c[0]), float(c[1])
        s = number(pixel_scale_m, "pixel_scale_m")
        if not s > 0:
            raise PolnavError(f"pixel_scale_m (metres per pixel on the mirror's rim plane) must be > 0, got {pixel_scale_m!r}")
        self._scale = s
        self._index = complex(fresnel.check_index(fresnel.ALUMINIUM_INDEX if index is None else index))
        self._rim_px = mirror.rim_radius_m / s
        if occlusion_radius_px is None:
            occ = DEFAULT_OCCLUSION_FRACTION * self._rim_px
        else:
            occ = number(occlusion_radius_px, "occlusion_radius_px")
            if not 0 <= occ < self._rim_px:
                raise PolnavError(
                    f"occlusion_radius_px must be in [0, {self._rim_px:.6g}) (the rim's radius in pixels, "
                    f"R / pixel_scale_m), got {occlusion_radius_px!r}"
                )
        self._occ_px = float(occ)
        self._theta_occ = float(mirror.normal_zenith(self._occ_px * s))
        self._max_theta = mirror.max_sky_zenith_rad
        self._min_abs_cos_delta = float(mueller.MIN_ABS_COS_DELTA if min_abs_cos_delta is None else min_abs_cos_delta)
        self._max_incidence = float(mueller.MAX_INCIDENCE_RAD if max_incidence_rad is None else max_incidence_rad)
        if not 0.0 <= self._min_abs_cos_delta <= 1.0:
            raise PolnavError(f"min_abs_cos_delta must be in [0, 1], got {min_abs_cos_delta!r}")
        if not 0.0 < self._max_incidence <= np.pi / 2:
            raise PolnavError(f"max_incidence_rad must be in (0, pi/2], got {max_incidence_rad!r}")

    # -- description ---------------------------------------------------------------------
    @property
    def mirror(self) -> Mirror:
        return self._mirror

    @property
    def index(self) -> complex:
        """The mirror's complex refractive index ``n + ik``."""
        return self._index

    @property
    def centre_px(self) -> tuple[float, float]:
        """``(cx, cy)``: the image of the mirror axis (pixels)."""
        return (self._cx, self._cy)

    @property
    def pixel_scale_m(self) -> float:
        """Metres on the mirror's rim plane per pixel."""
        return self._scale

    @property
    def occlusion_radius_px(self) -> float:
        """Radius (pixels) of the camera's own reflection: pixels nearer the centre are invalid."""
        return self._occ_px

    @property
    def rim_radius_px(self) -> float:
        """The rim's radius in pixels, ``R / pixel_scale_m``."""
        return self._rim_px

    @property
    def min_theta_rad(self) -> float:
        """Smallest sky angle from the upward axis shown (at the occlusion radius)."""
        return 2.0 * self._theta_occ

    def __repr__(self) -> str:
        if not hasattr(self, "_max_theta"):
            return object.__repr__(self)
        return (
            f"CatadioptricLens({self._mirror!r}, width={self._width}, height={self._height}, "
            f"centre_px=({self._cx:g}, {self._cy:g}), pixel_scale_m={self._scale:g}, index={self._index!r}, "
            f"occlusion_radius_px={self._occ_px:g}, max_theta_deg={math.degrees(self._max_theta):.3f})"
        )

    # -- geometry ------------------------------------------------------------------------
    def mirror_points(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Pixels ``(..., 2)`` -> mirror-plane points ``(..., 2)`` = ``(x, y)`` metres (camera
        frame), whether or not they lie on the mirror."""
        uv = last_axis(uv, 2, "uv")
        return np.stack([(uv[..., 0] - self._cx) * self._scale, (uv[..., 1] - self._cy) * self._scale], axis=-1)

    def _unproject(self, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        x = (uv[:, 0] - self._cx) * self._scale
        y = (uv[:, 1] - self._cy) * self._scale
        r = np.hypot(x, y)
        with np.errstate(invalid="ignore"):
            ok = (r >= self._occ_px * self._scale) & (r <= self._mirror.rim_radius_m)
        d = self._mirror.sky_directions(x, y)
        d[~ok] = np.nan
        return d

    def _project(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        theta, psi = _theta_psi(d)
        r = self._mirror.radius_of_normal_zenith(theta)
        with np.errstate(invalid="ignore"):
            ok = theta >= self._theta_occ * (1 - 1e-12) - 1e-15
        rp = r / self._scale
        uv = np.stack([self._cx + rp * np.cos(psi), self._cy + rp * np.sin(psi)], axis=-1)
        uv[~ok] = np.nan
        return uv

    def normal_zenith_of_rays(self, rays: ArrayLike) -> NDArray[np.float64]:
        """The mirror normal's zenith angle ``theta`` (= the incidence angle) at which each sky
        direction ``(..., 3)`` (camera frame) is reflected into the camera: half its angle from
        the upward axis; NaN where the mirror does not reach that angle."""
        d = unit(last_axis(rays, 3, "rays"))
        theta, _ = _theta_psi(d.reshape(-1, 3))
        theta = np.where(theta <= self._mirror.max_normal_zenith_rad * (1 + 1e-13), theta, np.nan)
        return theta.reshape(d.shape[:-1])

    # -- polarization --------------------------------------------------------------------
    def polarization_axes(self, rays: ArrayLike) -> NDArray[np.float64]:
        """The s direction of the reflection that brings each sky direction ``d`` ``(..., 3)``
        (camera frame) into the camera: perpendicular to the plane of incidence (which holds the
        mirror axis and ``d``), the tangential unit vector ``(-sin psi, cos psi, 0)``,
        ``psi = atan2(d_y, d_x)``; perpendicular to ``d``. The incident Stokes are in the frame
        ``(s, d x s)``. NaN for zero or non-finite rays; on the axis ``psi = 0``."""
        d = last_axis(rays, 3, "rays")
        flat = d.reshape(-1, 3)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(flat).all(-1) | ~(np.einsum("ij,ij->i", flat, flat) > 0)
        psi = np.arctan2(flat[:, 1], flat[:, 0])
        a = np.stack([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=-1)
        a[bad] = np.nan
        return a.reshape(d.shape)

    def image_aop(self, rays: ArrayLike, e_vectors: ArrayLike) -> NDArray[np.float64]:
        """Angle (radians, ``(-pi, pi]``) of E-vectors ``(..., 3)`` arriving along ``rays``,
        measured in the incident frame ``(s, d x s)`` of :meth:`polarization_axes`: the frame of
        the *calibrated* Stokes of a :class:`~polnav.camera.inverse.StokesImage` of this camera.
        It is not the AoP of the reflected light on the sensor (that depends on the DoP too:
        :meth:`stokes_transfer`)."""
        return super().image_aop(rays, e_vectors)

    def stokes_transfer(self, rays: ArrayLike) -> NDArray[np.float64]:
        """``(..., 3, 3)``: the mirror's linear Mueller block taking the incident Stokes of the
        light from each sky direction ``d`` (camera frame), in the frame ``(s, d x s)``, to the
        image-frame Stokes of the reflected light the polarizers see:
        ``linear_transfer(theta, index, s_angle_in=0, s_angle_out=psi + pi/2)`` (``s`` is at
        ``psi + 90 deg`` from image +x toward image +y). NaN where the mirror does not show ``d``."""
        theta, psi, shape = self._incidence(rays)
        t = mueller.linear_transfer(theta, self._index, np.zeros_like(psi), psi + np.pi / 2)
        return t.reshape(shape + (3, 3))

    def stokes_transfer_inverse(self, rays: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """``(T^-1 (..., 3, 3), well_conditioned (...,))``: the per-pixel calibration (thesis
        section 4.2.2) taking the reflected image-frame Stokes back to the incident ones in the
        frame ``(s, d x s)``, from :func:`polnav.optics.mueller.linear_transfer_inverse`.
        ``well_conditioned`` is the rule of :func:`~polnav.optics.mueller.incident_from_reflected`:
        False where the retardance is near a quarter wave (``|cos delta|`` below
        ``min_abs_cos_delta``: the reflected S2 carries almost nothing of the incident one),
        beyond ``max_incidence_rad`` (grazing), and where the mirror does not show ``d``."""
        theta, psi, shape = self._incidence(rays)
        psi_out = psi + np.pi / 2
        zero = np.zeros_like(psi)
        tinv = mueller.linear_transfer_inverse(theta, self._index, zero, psi_out)
        return tinv.reshape(shape + (3, 3)), self._well_conditioned(theta, psi_out).reshape(shape)

    def stokes_transfer_inverse_structured(self, rays: ArrayLike) -> StructuredInverse:
        """:meth:`stokes_transfer_inverse` as five numbers per ray instead of nine (module
        docstring, "Structure of the calibration"): the same inverse (to rounding) and the same
        ``well_conditioned`` mask, applied by :meth:`StructuredInverse.apply` in about half the
        time of the general per-sample 3x3 product."""
        theta, psi, shape = self._incidence(rays)
        psi_out = psi + np.pi / 2
        zero = np.zeros_like(psi)
        # The inverse in the s frames (no rotation): [[A', B', 0], [B', A', 0], [0, 0, C']] exactly.
        m = mueller.linear_transfer_inverse(theta, self._index, zero, zero)
        planes = np.empty((3, theta.size))
        planes[0], planes[1], planes[2] = m[:, 0, 0], m[:, 0, 1], m[:, 2, 2]
        # The rotation R3(psi_out) as linear_transfer_inverse computes it (cos and sin of 2 psi_out).
        alpha = 2 * psi_out
        w = np.cos(alpha) - 1j * np.sin(alpha)
        w[np.isnan(planes[0])] = complex(np.nan, np.nan)
        return StructuredInverse(planes.reshape((3,) + shape), w.reshape(shape),
                                 self._well_conditioned(theta, psi_out).reshape(shape))

    def _well_conditioned(self, theta: NDArray, psi_out: NDArray) -> NDArray[np.bool_]:
        # The conditioning rule is incident_from_reflected's own: ask it about a unit intensity.
        probe = np.broadcast_to(np.array([1.0, 0.0, 0.0]), theta.shape + (3,))
        _, good, _ = mueller.incident_from_reflected(probe, theta, self._index, np.zeros_like(psi_out), psi_out,
                                                     min_abs_cos_delta=self._min_abs_cos_delta,
                                                     max_incidence_rad=self._max_incidence)
        return good

    def _incidence(self, rays: ArrayLike) -> tuple[NDArray, NDArray, tuple[int, ...]]:
        d = unit(last_axis(rays, 3, "rays"))
        shape = d.shape[:-1]
        flat = d.reshape(-1, 3)
        theta, psi = _theta_psi(flat)
        theta = np.where(theta <= self._mirror.max_normal_zenith_rad * (1 + 1e-13), theta, np.nan)
        return theta, psi, shape


def _theta_psi(d: NDArray) -> tuple[NDArray, NDArray]:
    """Unit directions ``(N, 3)`` -> (half their angle from ``-z``, their azimuth ``atan2(y, x)``)."""
    rho = np.hypot(d[:, 0], d[:, 1])
    return 0.5 * np.arctan2(rho, -d[:, 2]), np.arctan2(d[:, 1], d[:, 0])
