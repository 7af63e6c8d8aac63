"""The thesis' catadioptric sensor (Shabayek 2012, ch. 4): a telecentric polarization camera
looking down the axis of a convex metallic mirror, which shows it the sky by reflection.

**Camera frame**: the telecentric camera's OpenCV frame (CONVENTIONS): ``x`` right in the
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

**Polarization** (CONVENTIONS "Catadioptric"; thesis eq. 4.2 to 4.9): the light arriving from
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

from polnav.camera.lens import LensModel, _last_axis
from polnav.camera.spec import CameraSpec
from polnav.errors import PolnavError
from polnav.geometry import unit
from polnav.optics import fresnel, mueller
from polnav.optics.mirrors import Mirror, mirror_from_spec
from polnav.parallel import map_chunks

__all__ = ["DEFAULT_OCCLUSION_FRACTION", "CatadioptricLens", "StructuredInverse", "catadioptric_lens_from_spec"]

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
        c = np.asarray(centre_px, dtype=np.float64) if _numeric(centre_px) else None
        if c is None or c.shape != (2,) or not np.all(np.isfinite(c)):
            raise PolnavError(f"centre_px must be two finite pixel coordinates [cx, cy], got {centre_px!r}")
        self._cx, self._cy = float(c[0]), float(c[1])
        s = _number(pixel_scale_m, "pixel_scale_m")
        if not s > 0:
            raise PolnavError(f"pixel_scale_m (metres per pixel on the mirror's rim plane) must be > 0, got {pixel_scale_m!r}")
        self._scale = s
        self._index = complex(fresnel.check_index(fresnel.ALUMINIUM_INDEX if index is None else index))
        self._rim_px = mirror.rim_radius_m / s
        if occlusion_radius_px is None:
            occ = DEFAULT_OCCLUSION_FRACTION * self._rim_px
        else:
            occ = _number(occlusion_radius_px, "occlusion_radius_px")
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
        uv = _last_axis(uv, 2, "uv")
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
        d = unit(_last_axis(rays, 3, "rays"))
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
        d = _last_axis(rays, 3, "rays")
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
        d = unit(_last_axis(rays, 3, "rays"))
        shape = d.shape[:-1]
        flat = d.reshape(-1, 3)
        theta, psi = _theta_psi(flat)
        theta = np.where(theta <= self._mirror.max_normal_zenith_rad * (1 + 1e-13), theta, np.nan)
        return theta, psi, shape


class StructuredInverse:
    """The catadioptric calibration ``T^-1`` of samples of shape ``S`` in its structured form
    (module docstring, "Structure of the calibration"): ``coefficients`` ``(3,) + S`` =
    ``(A', B', C')`` (planar, contiguous), ``rotation`` ``S`` complex ``w = cos 2g - i sin 2g``,
    ``well_conditioned`` ``S`` (as :meth:`CatadioptricLens.stokes_transfer_inverse`'s). NaN where
    the mirror does not show the ray. Arrays are made read-only."""

    __slots__ = ("coefficients", "rotation", "well_conditioned")

    def __init__(self, coefficients: NDArray, rotation: NDArray, well_conditioned: NDArray):
        coefficients = np.ascontiguousarray(coefficients, dtype=np.float64)
        rotation = np.ascontiguousarray(rotation, dtype=np.complex128)
        well_conditioned = np.ascontiguousarray(well_conditioned, dtype=bool)
        if coefficients.shape != (3,) + rotation.shape or well_conditioned.shape != rotation.shape:
            raise PolnavError(f"StructuredInverse: coefficients {coefficients.shape} must be (3,) + the shape of "
                              f"rotation {rotation.shape} and well_conditioned {well_conditioned.shape}")
        for a in (coefficients, rotation, well_conditioned):
            a.setflags(write=False)
        self.coefficients, self.rotation, self.well_conditioned = coefficients, rotation, well_conditioned

    @property
    def shape(self) -> tuple[int, ...]:
        return self.rotation.shape

    def matrices(self) -> NDArray[np.float64]:
        """The equivalent per-sample ``T^-1`` ``S + (3, 3)``, the same numbers as
        :meth:`CatadioptricLens.stokes_transfer_inverse`'s; a view of a planar ``(3, 3) + S``
        array (contiguous per coefficient, as :func:`polnav.camera.camera.apply_per_sample` wants)."""
        a, b, c = self.coefficients
        co, si = self.rotation.real, -self.rotation.imag
        T = np.empty((3, 3) + self.shape)
        T[0, 0], T[0, 1], T[0, 2] = a, b * co, b * si
        T[1, 0], T[1, 1], T[1, 2] = b, a * co, a * si
        T[2, 0], T[2, 1], T[2, 2] = b * 0.0, -c * si, c * co
        return np.moveaxis(T, (0, 1), (-2, -1))

    def apply(self, reflected: ArrayLike, out: NDArray | None = None, chunk: int = 1 << 18) -> NDArray[np.float64]:
        """Reflected image-frame linear Stokes ``S + (3,)`` -> incident ones ``S + (3,)``: the same
        as ``apply_per_sample(T^-1, reflected)`` to rounding, on the thread pool (``chunk``
        samples a task, in cache-sized pieces). ``out`` (optional): a C-contiguous float64 array
        ``S + (3,)`` for the result; it may be ``reflected`` itself (in place, which saves the
        page faults of a new 3-plane array), but must not otherwise overlap it. NaN in, NaN out;
        the result is not masked by :attr:`well_conditioned`."""
        x = np.asarray(reflected)
        if x.shape != self.shape + (3,):
            raise PolnavError(f"reflected Stokes must have shape {self.shape + (3,)}, got {x.shape}")
        x = np.ascontiguousarray(x, dtype=np.float64)
        if out is None:
            out = np.empty(x.shape)
        elif (not isinstance(out, np.ndarray) or out.shape != x.shape or out.dtype != np.float64
              or not out.flags.c_contiguous or not out.flags.writeable):
            raise PolnavError(f"out must be a writeable C-contiguous float64 array of shape {x.shape}")
        elif (out is not x and np.may_share_memory(out, x)
              and out.__array_interface__["data"][0] != x.__array_interface__["data"][0]):
            raise PolnavError("out may be the reflected Stokes array itself, but must not otherwise overlap it")
        n = self.rotation.size
        if n:
            _apply_structured(self.coefficients.reshape(3, n), self.rotation.reshape(n), x.reshape(n, 3),
                              out.reshape(n, 3), chunk)
        return out


def _apply_structured(k: NDArray, w: NDArray, xf: NDArray, of: NDArray, block: int, chunk: int = 1 << 14) -> None:
    """``of = T^-1 xf`` row by row, ``(n, 3)`` C-contiguous (``of`` may be ``xf``): blocks of
    ``block`` rows on the thread pool, each in chunks of ``chunk`` rows that stay in L1/L2
    (1 complex and 6 real passes over each, no transposes)."""
    a, b, c = k
    xc = xf[:, 1:].view(np.complex128)[:, 0]  # t1 + i t2
    oc = of[:, 1:].view(np.complex128)[:, 0]

    def work(j0: int, j1: int) -> None:
        t0 = np.empty(min(chunk, j1 - j0))
        tmp = np.empty_like(t0)
        for i0 in range(j0, j1, chunk):
            i1 = min(i0 + chunk, j1)
            m = i1 - i0
            x0, p = t0[:m], tmp[:m]
            o = of[i0:i1]
            ai, bi = a[i0:i1], b[i0:i1]
            np.copyto(x0, xf[i0:i1, 0])  # contiguous (faster twice), and before an in-place out overwrites it
            np.multiply(w[i0:i1], xc[i0:i1], out=oc[i0:i1])  # u1 + i u2, in the s frame
            o[:, 2] *= c[i0:i1]                               # S2 = C' u2
            np.multiply(ai, x0, out=o[:, 0])                  # S0 = A' t0 + B' u1
            np.multiply(bi, o[:, 1], out=p)
            o[:, 0] += p
            o[:, 1] *= ai                                     # S1 = B' t0 + A' u1
            np.multiply(bi, x0, out=p)
            o[:, 1] += p

    map_chunks(work, len(w), block)


def catadioptric_lens_from_spec(spec: CameraSpec) -> CatadioptricLens:
    """The :class:`CatadioptricLens` of a ``catadioptric`` :class:`~polnav.camera.spec.CameraSpec`
    (``mirror``, ``index``, ``pixel_scale_m``, ``centre_px`` required; no ``K``, ``D``,
    ``fov_deg``)."""
    if spec.model != "catadioptric":
        raise PolnavError(f'expected a "catadioptric" camera spec, got model {spec.model!r}')
    missing = [k for k in ("mirror", "index", "pixel_scale_m", "centre_px") if getattr(spec, k) is None]
    if missing:
        raise PolnavError("a catadioptric camera spec needs mirror, index, pixel_scale_m and centre_px; "
                          f"missing: {', '.join(missing)}")
    extra = [k for k in ("K", "D", "fov_deg") if getattr(spec, k) is not None]
    if extra:
        raise PolnavError(f"a catadioptric camera spec has no {', '.join(extra)} (the telecentric camera is "
                          "described by pixel_scale_m and centre_px, the field of view by the mirror)")
    return CatadioptricLens(mirror_from_spec(spec.mirror), spec.width, spec.height, spec.centre_px,
                            spec.pixel_scale_m, index=spec.index, occlusion_radius_px=spec.occlusion_radius_px)


def _theta_psi(d: NDArray) -> tuple[NDArray, NDArray]:
    """Unit directions ``(N, 3)`` -> (half their angle from ``-z``, their azimuth ``atan2(y, x)``)."""
    rho = np.hypot(d[:, 0], d[:, 1])
    return 0.5 * np.arctan2(rho, -d[:, 2]), np.arctan2(d[:, 1], d[:, 0])


def _numeric(x: object) -> bool:
    try:
        a = np.asarray(x)
    except (TypeError, ValueError):
        return False
    return a.dtype.kind in "iuf"


def _number(x: object, what: str) -> float:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise PolnavError(f"{what} must be a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise PolnavError(f"{what} must be finite, got {x!r}")
    return v
