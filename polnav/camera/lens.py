"""Lens models: pixels <-> rays in the OpenCV camera frame, and the polarization axes of a ray.

Frames (CONVENTIONS.md): rays are in the **OpenCV camera frame** (x right in the image, y down,
z along the optical axis into the scene); pixels are ``(u, v)`` = (column, row) with the origin
at the **centre** of the top-left pixel, in the units of the raw frame as stored.

* :class:`LensModel` -- the common interface (abstract).
* :class:`FisheyeLens` -- OpenCV fisheye / Kannala-Brandt (``cv2.fisheye``), valid beyond 90 deg.
* :class:`PinholeLens` -- OpenCV radial-tangential ``[k1, k2, p1, p2, k3]``.
* :func:`build_lens` -- the model a :class:`~polnav.camera.spec.CameraSpec` describes.

Everything is vectorized over any leading shape: ``(..., 2)`` pixels, ``(..., 3)`` rays.
Points outside the field of view come back as NaN rows, never as an exception.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.spec import CameraSpec
from polnav.errors import PolnavError
from polnav.geometry import unit

__all__ = ["FisheyeLens", "LensModel", "PinholeLens", "build_lens"]

_MAX_ITER = 100


class LensModel(ABC):
    """A rotationally symmetric lens on a ``width x height`` pixel grid.

    Subclasses implement :meth:`_project` (unit rays to pixels) and :meth:`_unproject` (pixels to
    unit rays); this class adds input checks, shapes, the image-bounds test, the pixel grids
    and :meth:`polarization_axes`. Instances are immutable; the arrays they expose are read-only.
    """

    def __init__(self, width: int, height: int):
        self._width, self._height = _check_size(width, height)
        self._K = None
        self._D = None

    def _set_camera_matrix(self, K: ArrayLike) -> None:
        """Check and store ``K`` (for the lenses that have one: fisheye and pinhole)."""
        K = np.array(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise PolnavError(f"K must be a finite 3x3 matrix, got {np.asarray(K).tolist()}")
        if K[1, 0] != 0 or np.any(K[2] != [0.0, 0.0, 1.0]):
            raise PolnavError(f"K must have the form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
        if K[0, 1] != 0:
            raise PolnavError(
                f"K[0][1] (skew) must be 0, got {K[0, 1]!r}: polnav does not model skew "
                "(cv2.fisheye takes it as a separate alpha and cv2.projectPoints ignores it)"
            )
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise PolnavError(f"K focal lengths fx, fy must be positive, got {K[0, 0]!r}, {K[1, 1]!r}")
        self._K = _readonly(K)
        self._fx, self._fy, self._cx, self._cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])

    # -- description --------------------------------------------------------------------
    @property
    def width(self) -> int:
        """Image width in pixels (columns)."""
        return self._width

    @property
    def height(self) -> int:
        """Image height in pixels (rows)."""
        return self._height

    @property
    def K(self) -> NDArray[np.float64] | None:
        """The 3x3 camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (pixels, read-only);
        None for a model without one (catadioptric)."""
        return self._K

    @property
    def D(self) -> NDArray[np.float64] | None:
        """The distortion coefficients as given (read-only); None for a model without them."""
        return self._D

    @property
    def max_theta_rad(self) -> float:
        """Largest valid off-axis angle of a ray (radians from camera +z)."""
        return self._max_theta

    def __repr__(self) -> str:
        if not hasattr(self, "_max_theta"):  # a half-built instance (in a traceback)
            return object.__repr__(self)
        return (
            f"{type(self).__name__}(fx={self._fx:g}, fy={self._fy:g}, cx={self._cx:g}, cy={self._cy:g}, "
            f"D={self.D.tolist()}, width={self._width}, height={self._height}, "
            f"max_theta_deg={np.degrees(self.max_theta_rad):.3f})"
        )

    # -- the two maps -------------------------------------------------------------------
    def pixel_to_ray(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates ``(..., 2)`` = ``(u, v)`` -> unit rays ``(..., 3)`` in the camera frame.

        Rows are NaN where the pixel lies outside the field of view (beyond
        :attr:`max_theta_rad`, or where the distortion cannot be inverted). Pixels outside the
        image rectangle are still mapped if the lens model covers them.
        """
        uv = _last_axis(uv, 2, "uv")
        shape = uv.shape[:-1]
        rays = _chunked(self._unproject, uv.reshape(-1, 2), 3)
        return rays.reshape(shape + (3,))

    def ray_to_pixel(self, rays: ArrayLike, inside_image: bool = True) -> NDArray[np.float64]:
        """Rays ``(..., 3)`` in the camera frame (any non-zero length) -> pixels ``(..., 2)``.

        Rows are NaN for zero or non-finite rays, rays outside the field of view and, with
        ``inside_image=True``, pixels outside ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``
        (the outer edges of the border pixels).
        """
        d = unit(_last_axis(rays, 3, "rays"))
        shape = d.shape[:-1]
        uv = _chunked(self._project, d.reshape(-1, 3), 2)
        if inside_image:
            with np.errstate(invalid="ignore"):
                ok = (
                    (uv[:, 0] >= -0.5)
                    & (uv[:, 0] <= self._width - 0.5)
                    & (uv[:, 1] >= -0.5)
                    & (uv[:, 1] <= self._height - 0.5)
                )
            uv[~ok] = np.nan
        return uv.reshape(shape + (2,))

    def rays_at(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
        """Unit rays for pixel coordinates ``u`` (columns) and ``v`` (rows) of any broadcastable
        shape ``S`` -> ``S + (3,)``. E.g. the 2x2 superpixel centres ``u = 2j + 0.5``,
        ``v = 2i + 0.5`` (``DofpLayout.superpixel_centers``)."""
        u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
        return self.pixel_to_ray(np.stack([u, v], axis=-1))

    def grid_pixels(self, step: float = 1, offset: float = 0.0) -> tuple[NDArray, NDArray]:
        """``(u, v)``, each ``(H', W')``, for the grid ``u = offset + step * j``,
        ``v = offset + step * i`` over all ``j, i >= 0`` whose points lie within the pixel centres
        ``[0, width - 1] x [0, height - 1]``. ``step=1, offset=0`` is the full frame;
        ``step=2, offset=0.5`` the 2x2 superpixel centres (``H' = height // 2``)."""
        step, offset = float(step), float(offset)
        if not (np.isfinite(step) and step > 0):
            raise PolnavError(f"grid step must be a positive number of pixels, got {step!r}")
        if not (np.isfinite(offset) and offset >= 0):
            raise PolnavError(f"grid offset must be a non-negative number of pixels, got {offset!r}")
        nu = int(np.floor((self._width - 1 - offset) / step + 1e-9)) + 1
        nv = int(np.floor((self._height - 1 - offset) / step + 1e-9)) + 1
        if nu < 1 or nv < 1:
            raise PolnavError(f"grid offset {offset!r} leaves no pixel of a {self._width}x{self._height} image")
        u = offset + step * np.arange(nu)
        v = offset + step * np.arange(nv)
        return np.meshgrid(u, v, indexing="xy")

    def grid_rays(self, step: float = 1, offset: float = 0.0) -> NDArray[np.float64]:
        """Unit rays ``(H', W', 3)`` of the pixel grid of :meth:`grid_pixels` (row-major: index
        ``[i, j]`` is the pixel ``u = offset + step * j``, ``v = offset + step * i``); NaN outside
        the field of view."""
        u, v = self.grid_pixels(step, offset)
        return self.rays_at(u, v)

    # -- polarization -------------------------------------------------------------------
    def polarization_axes(self, rays: ArrayLike) -> NDArray[np.float64]:
        """Unit vectors ``a_x`` ``(..., 3)`` (camera frame, perpendicular to each ray) that define
        the image angle of polarization: an E-vector ``E`` seen along ray ``d`` shows in the image
        at ``AoP = atan2(E . (d x a_x), E . a_x)``; ``a_y = d x a_x`` is the matching second axis.

        This is the CONVENTIONS rule for rotationally symmetric lenses: with ``phi =
        atan2(d_y, d_x)`` (the ray's azimuth about the optical axis) and ``chi`` the angle of
        ``E`` from ``e_theta`` (increasing off-axis angle) toward ``e_phi`` (increasing ``phi``),
        ``AoP = phi + chi``. Closed form ``a_x = cos(phi) e_theta - sin(phi) e_phi``, i.e. camera
        +x carried to ``d`` by the smallest rotation taking +z to ``d``; it is smooth on the axis,
        where ``a_x`` = camera +x and ``a_y`` = camera +y, and defined for all rays except the one
        pointing straight back (``-z``, NaN).

        ``phi`` is taken from the ray, so the pixel's direction from the principal point equals
        ``phi`` only for ``fx == fy``; the pinhole's tangential distortion (``p1``, ``p2``) is
        ignored here, since it breaks the rotational symmetry the rule rests on. Rays need not be
        unit; the result does not depend on the field of view.
        """
        d = _last_axis(rays, 3, "rays")
        return _chunked(_polarization_axes_unit, d.reshape(-1, 3), 3).reshape(d.shape)

    def image_aop(self, rays: ArrayLike, e_vectors: ArrayLike) -> NDArray[np.float64]:
        """Image angle of polarization (radians, from image +x toward image +y, in
        ``(-pi, pi]``; take it modulo pi) of E-vectors ``(..., 3)`` seen along ``rays``
        ``(..., 3)``, both in the camera frame: ``atan2(E . (d x a_x), E . a_x)`` with ``a_x``
        from :meth:`polarization_axes`. The component of ``E`` along the ray is ignored."""
        d = unit(_last_axis(rays, 3, "rays"))
        e = _last_axis(e_vectors, 3, "e_vectors")
        ax = self.polarization_axes(d)
        ay = np.cross(d, ax)
        return np.arctan2(np.sum(e * ay, axis=-1), np.sum(e * ax, axis=-1))

    def stokes_transfer(self, rays: ArrayLike) -> NDArray[np.float64] | None:
        """The linear Mueller block ``(..., 3, 3)`` taking the Stokes of the light arriving
        along each ray, in the frame ``(a_x, d x a_x)`` of :meth:`polarization_axes`, to the
        image-frame Stokes the polarizers see. ``None`` means identity: a lens keeps the
        polarization (CONVENTIONS' lens rule is already in the axes). A mirror is not identity."""
        return None

    def stokes_transfer_inverse(self, rays: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]] | None:
        """``(T^-1 (..., 3, 3), well_conditioned (...,))`` undoing :meth:`stokes_transfer`, or
        ``None`` for identity. Where ``well_conditioned`` is False the inverse is not to be used."""
        return None

    # -- for subclasses -----------------------------------------------------------------
    @abstractmethod
    def _project(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(N, 3)`` unit rays (NaN rows allowed) -> ``(N, 2)`` pixels, NaN outside the FOV."""

    @abstractmethod
    def _unproject(self, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(N, 2)`` pixels -> ``(N, 3)`` unit rays, NaN outside the FOV."""


class FisheyeLens(LensModel):
    """OpenCV fisheye / Kannala-Brandt lens (the ``cv2.fisheye`` model, CONVENTIONS ``fisheye``).

    A ray at off-axis angle ``theta`` and azimuth ``phi`` lands at normalized radius
    ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``,
    ``x' = theta_d cos(phi)``, ``y' = theta_d sin(phi)``, then ``u = fx x' + cx``,
    ``v = fy y' + cy``. Unlike ``cv2.fisheye.projectPoints`` (which takes ``theta = atan(r)`` of
    ``x/z`` and so folds rays behind the camera onto the front), ``theta = atan2(rho, z)`` here,
    so lenses wider than 180 deg work.

    The field of view is ``theta <= max_theta_rad``: up to where the polynomial stops increasing
    (so the map is one-to-one), and no further than ``max_theta_rad`` if given, and ``pi``.
    Pixel -> ray inverts the polynomial by vectorized, bracketed Newton iteration.

    ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (skew is rejected), ``D = [k1, k2, k3, k4]``.
    """

    def __init__(self, K: ArrayLike, D: ArrayLike, width: int, height: int, max_theta_rad: float | None = None):
        super().__init__(width, height)
        self._set_camera_matrix(K)
        D = np.array(D, dtype=np.float64).reshape(-1) if np.size(D) else np.zeros(0)
        if D.shape != (4,) or not np.all(np.isfinite(D)):
            raise PolnavError(f"fisheye D must be 4 finite numbers [k1, k2, k3, k4], got {np.asarray(D).tolist()}")
        self._D = _readonly(D)
        # theta_d = theta * P(theta^2); coefficients of P in ascending powers of theta^2.
        self._c = np.concatenate([[1.0], D])
        self._dc = self._c * (2 * np.arange(5) + 1)  # d theta_d / d theta, in powers of theta^2
        limit = _first_fold(lambda th: _horner(th * th, self._dc), np.pi)
        self._max_theta = _cap_theta(limit, max_theta_rad, np.pi)
        self._max_theta_d = float(self._theta_d(np.array(self._max_theta)))

    def _theta_d(self, th: NDArray) -> NDArray:
        return th * _horner(th * th, self._c)

    def _project(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        rho = np.hypot(dx, dy)
        theta = np.arctan2(rho, dz)
        td = self._theta_d(theta)
        with np.errstate(invalid="ignore", divide="ignore"):
            # theta_d / rho -> 1 on the axis; straight back (rho = 0, z < 0) has no azimuth.
            scale = np.where(rho > 0, td / rho, np.where(dz > 0, 1.0, np.nan))
            valid = theta <= self._max_theta
        uv = np.stack([self._fx * scale * dx + self._cx, self._fy * scale * dy + self._cy], axis=-1)
        uv[~valid] = np.nan
        return uv

    def _unproject(self, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        xd = (uv[:, 0] - self._cx) / self._fx
        yd = (uv[:, 1] - self._cy) / self._fy
        td = np.hypot(xd, yd)
        theta = _invert_increasing(self._theta_d, lambda t: _horner(t * t, self._dc),
                                   td, self._max_theta, self._max_theta_d)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(td > 0, np.sin(theta) / td, 1.0)
        rays = np.stack([s * xd, s * yd, np.cos(theta)], axis=-1)
        rays[~np.isfinite(theta)] = np.nan
        return rays


class PinholeLens(LensModel):
    """OpenCV pinhole lens with radial-tangential distortion (``cv2.projectPoints``, CONVENTIONS
    ``pinhole``), ``D = [k1, k2, p1, p2, k3]`` (0, 4 or 5 coefficients; missing ones are 0).

    A ray ``d`` with ``d_z > 0`` maps to ``x = d_x/d_z``, ``y = d_y/d_z``, ``r^2 = x^2 + y^2``,
    ``x' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)``,
    ``y' = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y``, then
    ``u = fx x' + cx``, ``v = fy y' + cy``.

    The field of view is ``d_z > 0`` and, if the radial factor ``r (1 + k1 r^2 + ...)`` stops
    increasing at some radius, no further than that (``max_theta_rad = atan`` of it, else
    ``pi/2``, exclusive). Pixel -> ray starts from the inverse of the radial part and refines by
    2-D Newton iteration (like ``cv2.undistortPoints`` but converged to machine precision); pixels
    whose residual stays above ~1e-11 (normalized units) or that land beyond the valid radius are
    NaN.
    """

    def __init__(self, K: ArrayLike, D: ArrayLike, width: int, height: int, max_theta_rad: float | None = None):
        super().__init__(width, height)
        self._set_camera_matrix(K)
        D = np.array(D, dtype=np.float64).reshape(-1) if np.size(D) else np.zeros(0)
        if D.shape not in ((0,), (4,), (5,)) or not np.all(np.isfinite(D)):
            raise PolnavError(
                f"pinhole D must be 0, 4 or 5 finite numbers [k1, k2, p1, p2(, k3)], got {np.asarray(D).tolist()}"
            )
        self._D = _readonly(D)
        d5 = np.zeros(5)
        d5[: D.size] = D
        self._k1, self._k2, self._p1, self._p2, self._k3 = (float(x) for x in d5)
        self._c = np.array([1.0, self._k1, self._k2, self._k3])  # radial factor, powers of r^2
        self._dc = self._c * (2 * np.arange(4) + 1)
        # Look for the fold in theta, up to where r = tan(theta) reaches 1e8 (z ~ 1e-8 |d|).
        theta_hi = float(np.arctan(1e8))
        fold = _first_fold(lambda th: _horner(np.tan(th) ** 2, self._dc), theta_hi)
        if fold < theta_hi:
            self._max_theta = fold
            self._r_max = float(np.tan(fold))
        else:
            self._max_theta = float(np.pi / 2)
            self._r_max = 1e8
        self._max_theta = _cap_theta(self._max_theta, max_theta_rad, np.pi / 2)
        self._g_max = float(self._radial(np.array(self._r_max)))
        self._table = np.tan(np.linspace(0.0, np.arctan(self._r_max), 4097))  # even in angle
        self._table[-1] = self._r_max

    def _radial(self, r: NDArray) -> NDArray:
        return r * _horner(r * r, self._c)

    def _distort(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray]:
        r2 = x * x + y * y
        rad = _horner(r2, self._c)
        xy2 = 2.0 * x * y
        return (
            x * rad + self._p1 * xy2 + self._p2 * (r2 + 2.0 * x * x),
            y * rad + self._p1 * (r2 + 2.0 * y * y) + self._p2 * xy2,
        )

    def _project(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            valid = (dz > 0) & (np.arctan2(np.hypot(dx, dy), dz) <= self._max_theta)
            z = np.where(valid, dz, 1.0)
            x, y = dx / z, dy / z
            xd, yd = self._distort(x, y)
        uv = np.stack([self._fx * xd + self._cx, self._fy * yd + self._cy], axis=-1)
        uv[~valid] = np.nan
        return uv

    def _unproject(self, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        xd = (uv[:, 0] - self._cx) / self._fx
        yd = (uv[:, 1] - self._cy) / self._fy
        rd = np.hypot(xd, yd)
        # Start from the inverse of the radial part (clamped to the valid radius).
        r0 = _invert_increasing(self._radial, lambda r: _horner(r * r, self._dc),
                                np.minimum(rd, self._g_max), self._r_max, self._g_max, self._table)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(rd > 0, r0 / rd, 1.0)
        x, y = s * xd, s * yd
        x, y = self._newton(x, y, xd, yd)
        with np.errstate(invalid="ignore", over="ignore"):
            ex, ey = self._distort(x, y)
            res = np.hypot(ex - xd, ey - yd)
            ok = (res <= 1e-11 * (1.0 + rd)) & (np.hypot(x, y) <= self._r_max * (1 + 1e-12))
        rays = unit(np.stack([x, y, np.ones_like(x)], axis=-1))
        rays[~ok] = np.nan
        return rays


    def _newton(self, x: NDArray, y: NDArray, xd: NDArray, yd: NDArray) -> tuple[NDArray, NDArray]:
        """2-D Newton on ``distort(x, y) = (xd, yd)`` from ``(x, y)``, on the unconverged points only."""
        k1, k2, k3, p1, p2 = self._k1, self._k2, self._k3, self._p1, self._p2
        x, y = x.copy(), y.copy()
        idx = np.arange(x.size)
        xa, ya, xda, yda = x, y, xd, yd
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for _ in range(_MAX_ITER):
                r2 = xa * xa + ya * ya
                rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                drad = 2.0 * k1 + r2 * (4.0 * k2 + r2 * 6.0 * k3)  # d rad / dx = drad * x
                fx_ = xa * rad + 2.0 * p1 * xa * ya + p2 * (r2 + 2.0 * xa * xa) - xda
                fy_ = ya * rad + p1 * (r2 + 2.0 * ya * ya) + 2.0 * p2 * xa * ya - yda
                j11 = rad + drad * xa * xa + 2.0 * p1 * ya + 6.0 * p2 * xa
                j12 = drad * xa * ya + 2.0 * p1 * xa + 2.0 * p2 * ya
                j22 = rad + drad * ya * ya + 6.0 * p1 * ya + 2.0 * p2 * xa
                det = j11 * j22 - j12 * j12
                sx = (j22 * fx_ - j12 * fy_) / det
                sy = (j11 * fy_ - j12 * fx_) / det
                xa, ya = xa - sx, ya - sy
                x[idx], y[idx] = xa, ya
                keep = np.hypot(sx, sy) > 4e-16 * (1.0 + np.hypot(xa, ya))  # NaN steps stop
                if not keep.any():
                    break
                idx, xa, ya, xda, yda = idx[keep], xa[keep], ya[keep], xda[keep], yda[keep]
        return x, y


def build_lens(spec: CameraSpec) -> LensModel:
    """The lens model a camera description describes (``spec.model``: ``fisheye``, ``pinhole``
    or ``catadioptric``); ``spec.fov_deg`` caps a lens' off-axis angle at half of it. A
    catadioptric spec builds a :class:`~polnav.camera.catadioptric.CatadioptricLens`."""
    if spec.model == "catadioptric":
        from polnav.camera.catadioptric import catadioptric_lens_from_spec

        return catadioptric_lens_from_spec(spec)
    half = None if spec.fov_deg is None else float(np.deg2rad(spec.fov_deg) / 2)
    if spec.model == "fisheye":
        return FisheyeLens(spec.K, spec.D, spec.width, spec.height, max_theta_rad=half)
    if spec.model == "pinhole":
        return PinholeLens(spec.K, spec.D, spec.width, spec.height, max_theta_rad=half)
    raise PolnavError(f'camera model must be "fisheye", "pinhole" or "catadioptric", got {spec.model!r}')


# -- helpers ------------------------------------------------------------------------------
def _cap_theta(limit: float, max_theta_rad: float | None, hi: float) -> float:
    """The valid off-axis angle: ``limit``, capped by a given ``max_theta_rad`` in (0, hi]."""
    if max_theta_rad is None:
        return float(limit)
    m = float(max_theta_rad)
    if not (np.isfinite(m) and 0 < m <= hi):
        raise PolnavError(f"max_theta_rad must be an angle in (0, {hi:.6g}] radians, got {max_theta_rad!r}")
    return float(min(limit, m))


def _polarization_axes_unit(d: NDArray) -> NDArray:
    """:meth:`LensModel.polarization_axes` on ``(N, 3)`` rays. For a unit ray the closed form is
    already unit (``|a|^2 = 1 + dx^2 (1 - c (1 + dz)) = 1``), so only the ray is normalized."""
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.sqrt(np.einsum("ij,ij->i", d, d))
        dx, dy, dz = d[:, 0] / n, d[:, 1] / n, d[:, 2] / n
        # (1 - cos theta) cos^2 phi and (1 - cos theta) cos phi sin phi, two stable forms.
        front = dz > -0.5
        c = 1.0 / (1.0 + np.where(front, dz, 0.0))
        rho2 = dx * dx + dy * dy
        back = (1.0 - dz) / rho2
        xx = np.where(front, c * dx * dx, back * dx * dx)
        xy = np.where(front, c * dx * dy, back * dx * dy)
    a = np.empty_like(d)
    a[:, 0], a[:, 1], a[:, 2] = 1.0 - xx, -xy, -dx
    a[~(n > 0) | (~front & (rho2 == 0))] = np.nan  # zero, or straight back: no azimuth
    return a


def _chunked(fn, a: NDArray, n_out: int, chunk: int = 1 << 15) -> NDArray:
    """``fn`` on row blocks of ``a`` (cache-sized blocks run several times faster in numpy)."""
    if a.shape[0] <= chunk:
        return fn(a)
    out = np.empty((a.shape[0], n_out))
    for i in range(0, a.shape[0], chunk):
        out[i : i + chunk] = fn(a[i : i + chunk])
    return out


def _horner(t: NDArray, c: NDArray) -> NDArray:
    """``c[0] + c[1] t + c[2] t^2 + ...``."""
    out = np.full_like(np.asarray(t, dtype=np.float64), c[-1])
    for ck in c[-2::-1]:
        out = out * t + ck
    return out


def _readonly(a: NDArray) -> NDArray:
    a.flags.writeable = False
    return a


def _check_size(width: int, height: int) -> tuple[int, int]:
    out = []
    for name, x in (("width", width), ("height", height)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1:
            raise PolnavError(f"image {name} must be a positive integer number of pixels, got {x!r}")
        out.append(int(x))
    return out[0], out[1]


def _last_axis(a: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != n:
        raise PolnavError(f"{name} must have shape (..., {n}), got {a.shape}")
    return a


def _first_fold(deriv, hi: float) -> float:
    """Smallest ``x`` in ``(0, hi]`` where ``deriv(x) <= 0`` (``deriv(0) = 1 > 0``), else ``hi``."""
    x = np.linspace(0.0, hi, 20001)
    g = deriv(x)
    bad = np.flatnonzero(~(g > 0))
    if bad.size == 0:
        return float(hi)
    lo, up = float(x[bad[0] - 1]), float(x[bad[0]])
    for _ in range(200):  # bisection to the last representable float
        mid = 0.5 * (lo + up)
        if mid <= lo or mid >= up:
            break
        if deriv(np.array(mid)) > 0:
            lo = mid
        else:
            up = mid
    return lo


def _invert_increasing(f, df, y: NDArray, x_max: float, y_max: float, table: NDArray | None = None) -> NDArray:
    """Solve ``f(x) = y`` for ``x`` in ``[0, x_max]``, ``f`` increasing there with ``f(0) = 0``
    and ``f(x_max) = y_max``: vectorized Newton, bisection whenever a step leaves the bracket;
    each pass works only on the points not yet converged. NaN for ``y`` outside ``[0, y_max]``
    (or non-finite) and where the residual did not reach ~1e-12. ``table``: increasing
    abscissae from 0 to ``x_max`` for the starting guess (default: 4097 evenly spaced)."""
    y = np.asarray(y, dtype=np.float64)
    valid = (y >= 0) & (y <= y_max)
    yy = np.where(valid, y, 0.0)
    # Start from a dense table of f (f is increasing, so the table inverts by interpolation).
    xt = np.linspace(0.0, x_max, 4097) if table is None else table
    x = np.interp(yy, f(xt), xt)
    idx = np.arange(yy.size)
    xa, ya = x.copy(), yy.copy()
    lo, hi = np.zeros_like(ya), np.full_like(ya, x_max)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(_MAX_ITER):
            r = f(xa) - ya
            lo = np.where(r <= 0, xa, lo)
            hi = np.where(r >= 0, xa, hi)
            xn = xa - r / df(xa)
            xn = np.where((xn >= lo) & (xn <= hi), xn, 0.5 * (lo + hi))
            done = (np.abs(xn - xa) <= 4e-16 * (1.0 + xa)) | (r == 0)
            x[idx] = xn
            keep = ~done
            if not keep.any():
                break
            idx, xa, ya, lo, hi = idx[keep], xn[keep], ya[keep], lo[keep], hi[keep]
        valid &= np.abs(f(x) - yy) <= 1e-12 * (1.0 + yy)
    return np.where(valid, x, np.nan)
