"""The OpenCV fisheye / Kannala-Brandt lens (``cv2.fisheye``), valid beyond 90 deg."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera._arrays import readonly
from polnav.camera._radial import cap_theta, first_fold, horner, invert_increasing
from polnav.camera.lens import LensModel
from polnav.errors import PolnavError

__all__ = ["FisheyeLens"]


class FisheyeLens(LensModel):
    """OpenCV fisheye / Kannala-Brandt lens (the ``cv2.fisheye`` model, docs/conventions.md ``fisheye``).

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
        self._D = readonly(D)
        # theta_d = theta * P(theta^2); coefficients of P in ascending powers of theta^2.
        self._c = np.concatenate([[1.0], D])
        self._dc = self._c * (2 * np.arange(5) + 1)  # d theta_d / d theta, in powers of theta^2
        limit = first_fold(lambda th: horner(th * th, self._dc), np.pi)
        self._max_theta = cap_theta(limit, max_theta_rad, np.pi)
        self._max_theta_d = float(self._theta_d(np.array(self._max_theta)))

    def _theta_d(self, th: NDArray) -> NDArray:
        return th * horner(th * th, self._c)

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
        rays = np.full((len(td), 3), np.nan)
        inside = np.flatnonzero(td <= self._max_theta_d)  # the others are outside the FOV (or NaN)
        td, xd, yd = td[inside], xd[inside], yd[inside]
        theta = invert_increasing(self._theta_d, lambda t: horner(t * t, self._dc),
                                   td, self._max_theta, self._max_theta_d)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(td > 0, np.sin(theta) / td, 1.0)
        found = np.isfinite(theta)
        rays[inside[found]] = np.stack([s * xd, s * yd, np.cos(theta)], axis=-1)[found]
        return rays
