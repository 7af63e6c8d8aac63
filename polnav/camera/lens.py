"""The lens interface: pixels <-> rays in the OpenCV camera frame, and the polarization axes of
a ray (docs/conventions.md).

Rays are in the **OpenCV camera frame** (x right in the image, y down, z along the optical
axis into the scene); pixels are ``(u, v)`` = (column, row) with the origin at the **centre**
of the top-left pixel, in the units of the raw frame as stored. Everything is vectorized over
any leading shape: ``(..., 2)`` pixels, ``(..., 3)`` rays. Points outside the field of view
come back as NaN rows, never as an exception. The models: :class:`~polnav.camera.fisheye.FisheyeLens`,
:class:`~polnav.camera.pinhole.PinholeLens`, :class:`~polnav.camera.catadioptric.CatadioptricLens`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera._arrays import chunked, last_axis, readonly
from polnav.errors import PolnavError
from polnav.geometry import unit

__all__ = ["LensModel", "check_camera_matrix", "check_image_size"]


class LensModel(ABC):
    """A rotationally symmetric lens on a ``width x height`` pixel grid.

    Subclasses implement :meth:`_project` (unit rays to pixels) and :meth:`_unproject` (pixels to
    unit rays); this class adds input checks, shapes, the image-bounds test, the pixel grids
    and :meth:`polarization_axes`. Instances are immutable; the arrays they expose are read-only.
    """

    def __init__(self, width: int, height: int):
        self._width, self._height = check_image_size(width, height)
        self._K = None
        self._D = None

    def _set_camera_matrix(self, K: ArrayLike) -> None:
        """Check and store ``K`` (for the lenses that have one: fisheye and pinhole)."""
        K = readonly(check_camera_matrix(K))
        self._K = K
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
        uv = last_axis(uv, 2, "uv")
        shape = uv.shape[:-1]
        rays = chunked(self._unproject, uv.reshape(-1, 2), 3)
        return rays.reshape(shape + (3,))

    def ray_to_pixel(self, rays: ArrayLike, inside_image: bool = True) -> NDArray[np.float64]:
        """Rays ``(..., 3)`` in the camera frame (any non-zero length) -> pixels ``(..., 2)``.

        Rows are NaN for zero or non-finite rays, rays outside the field of view and, with
        ``inside_image=True``, pixels outside ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``
        (the outer edges of the border pixels).
        """
        d = unit(last_axis(rays, 3, "rays"))
        shape = d.shape[:-1]
        uv = chunked(self._project, d.reshape(-1, 3), 2)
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

        This is the docs/conventions.md rule for rotationally symmetric lenses: with ``phi =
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
        d = last_axis(rays, 3, "rays")
        return chunked(_polarization_axes_unit, d.reshape(-1, 3), 3).reshape(d.shape)

    def image_aop(self, rays: ArrayLike, e_vectors: ArrayLike) -> NDArray[np.float64]:
        """Image angle of polarization (radians, from image +x toward image +y, in
        ``(-pi, pi]``; take it modulo pi) of E-vectors ``(..., 3)`` seen along ``rays``
        ``(..., 3)``, both in the camera frame: ``atan2(E . (d x a_x), E . a_x)`` with ``a_x``
        from :meth:`polarization_axes`. The component of ``E`` along the ray is ignored."""
        d = unit(last_axis(rays, 3, "rays"))
        e = last_axis(e_vectors, 3, "e_vectors")
        ax = self.polarization_axes(d)
        ay = np.cross(d, ax)
        return np.arctan2(np.sum(e * ay, axis=-1), np.sum(e * ax, axis=-1))

    def stokes_transfer(self, rays: ArrayLike) -> NDArray[np.float64] | None:
        """The linear Mueller block ``(..., 3, 3)`` taking the Stokes of the light arriving
        along each ray, in the frame ``(a_x, d x a_x)`` of :meth:`polarization_axes`, to the
        image-frame Stokes the polarizers see. ``None`` means identity: a lens keeps the
        polarization (the lens rule of docs/conventions.md is already in the axes). A mirror is not identity."""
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


def check_camera_matrix(K: ArrayLike) -> NDArray[np.float64]:
    """``K`` as a new float64 3x3 array ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` with
    ``fx, fy > 0`` and no skew; raises PolnavError saying what is wrong."""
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
    return K


def check_image_size(width: int, height: int) -> tuple[int, int]:
    """``(width, height)`` as positive ints; PolnavError naming the bad one."""
    out = []
    for name, x in (("width", width), ("height", height)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1:
            raise PolnavError(f"image {name} must be a positive integer number of pixels, got {x!r}")
        out.append(int(x))
    return out[0], out[1]


def _polarization_axes_unit(d: NDArray) -> NDArray:
    """:meth:`LensModel.polarization_axes` on ``(N, 3)`` rays: ``a = (1 - f dx^2, -f dx dy, -dx)``
    with ``f = (1 - cos theta) / sin^2 theta`` in its stable form for each hemisphere,
    ``1 / (1 + dz)`` or ``(1 - dz) / (dx^2 + dy^2)``. For a unit ray the closed form is already
    unit (``|a|^2 = 1 + dx^2 (1 - f (1 + dz)) = 1``), so only the ray is normalized."""
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.sqrt(np.einsum("ij,ij->i", d, d))
        dx, dy, dz = d[:, 0] / n, d[:, 1] / n, d[:, 2] / n
        front = dz > -0.5
        rho2 = dx * dx + dy * dy
        f = np.where(front, 1.0 / (1.0 + np.where(front, dz, 0.0)), (1.0 - dz) / rho2)
        fx = f * dx
    a = np.empty_like(d)
    a[:, 0], a[:, 1], a[:, 2] = 1.0 - fx * dx, -(fx * dy), -dx
    a[~(n > 0) | (~front & (rho2 == 0))] = np.nan  # zero, or straight back: no azimuth
    return a
