"""The OpenCV pinhole lens with radial-tangential distortion (``cv2.projectPoints``)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera._arrays import readonly
from polnav.camera._radial import MAX_ITER, cap_theta, first_fold, horner, invert_increasing
from polnav.camera.lens import LensModel
from polnav.errors import PolnavError
from polnav.geometry import unit

__all__ = ["PinholeLens"]


class PinholeLens(LensModel):
    """OpenCV pinhole lens with radial-tangential distortion (``cv2.projectPoints``, docs/conventions.md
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
        self._D = readonly(D)
        d5 = np.zeros(5)
        d5[: D.size] = D
        self._k1, self._k2, self._p1, self._p2, self._k3 = (float(x) for x in d5)
        self._c = np.array([1.0, self._k1, self._k2, self._k3])  # radial factor, powers of r^2
        self._dc = self._c * (2 * np.arange(4) + 1)
        # Look for the fold in theta, up to where r = tan(theta) reaches 1e8 (z ~ 1e-8 |d|).
        theta_hi = float(np.arctan(1e8))
        fold = first_fold(lambda th: horner(np.tan(th) ** 2, self._dc), theta_hi)
        if fold < theta_hi:
            self._max_theta = fold
            self._r_max = float(np.tan(fold))
        else:
            self._max_theta = float(np.pi / 2)
            self._r_max = 1e8
        self._max_theta = cap_theta(self._max_theta, max_theta_rad, np.pi / 2)
        self._g_max = float(self._radial(np.array(self._r_max)))
        self._table = np.tan(np.linspace(0.0, np.arctan(self._r_max), 4097))  # even in angle
        self._table[-1] = self._r_max

    def _radial(self, r: NDArray) -> NDArray:
        return r * horner(r * r, self._c)

    def _distort(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray]:
        r2 = x * x + y * y
        rad = horner(r2, self._c)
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
        r0 = invert_increasing(self._radial, lambda r: horner(r * r, self._dc),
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
            for _ in range(MAX_ITER):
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
