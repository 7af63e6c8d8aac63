"""A polarization camera: lens, polarizer layout, sensor and mounting, built from a spec."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from polnav.camera._arrays import readonly as _readonly
from polnav.camera.lens import LensModel
from polnav.camera.polarizer import DofpLayout, StackLayout, layout_from_spec
from polnav.camera.sensor import SensorModel
from polnav.camera.spec import CameraSpec
from polnav.camera.structured_inverse import StructuredInverse
from polnav.errors import PolnavError
from polnav.parallel import map_chunks

__all__ = ["Camera", "apply_per_sample"]


@dataclass(frozen=True, eq=False)
class Camera:
    """Everything that turns sky radiance into a raw frame, and back.

    ``R_body_camera`` maps camera vectors (OpenCV frame) to body FRD. Per-pixel ray maps are
    computed once and cached (they are read-only arrays).
    """

    spec: CameraSpec
    lens: LensModel = field(init=False)
    layout: DofpLayout | StackLayout = field(init=False)
    sensor: SensorModel = field(init=False)

    def __post_init__(self) -> None:
        spec = self.spec
        if not isinstance(spec, CameraSpec):
            raise PolnavError(f"a Camera is built from a camera spec (FisheyeSpec, PinholeSpec or CatadioptricSpec), "
                              f"got {type(spec).__name__}")
        object.__setattr__(self, "lens", spec.lens())
        object.__setattr__(self, "layout", layout_from_spec(spec.polarizer))
        object.__setattr__(self, "sensor", SensorModel.from_spec(spec.sensor, spec.bit_depth, spec.black_level))

    @property
    def width(self) -> int:
        return self.spec.width

    @property
    def height(self) -> int:
        return self.spec.height

    @property
    def is_dofp(self) -> bool:
        return isinstance(self.layout, DofpLayout)

    @property
    def R_body_camera(self) -> NDArray[np.float64]:
        return np.asarray(self.spec.R_body_camera, dtype=np.float64)

    @cached_property
    def pixel_rays(self) -> NDArray[np.float64]:
        """``(H, W, 3)`` unit rays of every raw pixel centre, camera frame, NaN outside the FOV."""
        return _readonly(self.lens.grid_rays())

    @cached_property
    def pixel_axes(self) -> NDArray[np.float64]:
        """``(H, W, 3)`` polarization reference axes ``a_x`` of :attr:`pixel_rays`."""
        return _readonly(self.lens.polarization_axes(self.pixel_rays))

    @cached_property
    def superpixel_rays(self) -> NDArray[np.float64]:
        """``(H/2, W/2, 3)`` rays of the 2x2 superpixel centres (``u = 2j + 0.5``, ``v = 2i + 0.5``)."""
        return _readonly(self.lens.grid_rays(step=2, offset=0.5))

    @cached_property
    def superpixel_axes(self) -> NDArray[np.float64]:
        """``(H/2, W/2, 3)`` polarization reference axes of :attr:`superpixel_rays`."""
        return _readonly(self.lens.polarization_axes(self.superpixel_rays))


    def sample_transfer_inverse(self, superpixel: bool) -> tuple[NDArray, NDArray] | None:
        """The lens' Stokes-transfer inverse at the superpixel or pixel rays (cached), or None.

        Returns ``(T^-1, well_conditioned)``: ``T^-1`` ``(h, w, 3, 3)`` is a view of a planar
        ``(3, 3, h*w)`` array (contiguous per coefficient, as :func:`apply_per_sample` wants)."""
        key = "_tinv_super" if superpixel else "_tinv_pixel"
        if key not in self.__dict__:
            rays = self.superpixel_rays if superpixel else self.pixel_rays
            structured = self.sample_structured_inverse(superpixel)
            if structured is not None:  # the same matrices, without computing the lens twice
                view = structured.matrices()
                _readonly(view.base if view.base is not None else view)
                self.__dict__[key] = (_readonly(view), structured.well_conditioned)
                return self.__dict__[key]
            flat = rays.reshape(-1, 3)
            ok = np.isfinite(flat[:, 0])
            got = self.lens.stokes_transfer_inverse(flat[ok]) if ok.any() else None
            if got is None:
                self.__dict__[key] = None
            else:
                planar = np.full((3, 3, len(flat)), np.nan)
                good = np.zeros(len(flat), bool)
                planar[:, :, ok] = np.moveaxis(got[0], 0, -1)
                good[ok] = got[1]
                view = np.moveaxis(_readonly(planar), -1, 0).reshape(rays.shape[:-1] + (3, 3))
                self.__dict__[key] = (view, _readonly(good.reshape(rays.shape[:-1])))
        return self.__dict__[key]

    def sample_structured_inverse(self, superpixel: bool) -> StructuredInverse | None:
        """The lens' Stokes-transfer inverse at the superpixel or pixel rays in structured form
        (cached): a :class:`~polnav.camera.structured_inverse.StructuredInverse` of shape ``(h, w)``,
        or None if the lens has no such form (or no transfer at all)."""
        key = "_sinv_super" if superpixel else "_sinv_pixel"
        if key not in self.__dict__:
            structured = getattr(self.lens, "stokes_transfer_inverse_structured", None)
            got = None
            if structured is not None:
                rays = self.superpixel_rays if superpixel else self.pixel_rays
                flat = rays.reshape(-1, 3)
                ok = np.isfinite(flat[:, 0])
                if ok.any():
                    part = structured(flat[ok])
                    coefficients = np.full((3, len(flat)), np.nan)
                    rotation = np.full(len(flat), complex(np.nan, np.nan))
                    good = np.zeros(len(flat), bool)
                    coefficients[:, ok] = part.coefficients
                    rotation[ok] = part.rotation
                    good[ok] = part.well_conditioned
                    hw = rays.shape[:-1]
                    got = StructuredInverse(coefficients.reshape((3,) + hw), rotation.reshape(hw), good.reshape(hw))
            self.__dict__[key] = got
        return self.__dict__[key]

    def calibrate_stokes(self, stokes: NDArray, superpixel: bool, overwrite: bool = False) -> NDArray:
        """Reflected image-frame Stokes ``(h, w, 3)`` at the superpixel or pixel rays -> the
        incident ones: ``apply_per_sample(T^-1, stokes)`` with ``T^-1`` of
        :meth:`sample_transfer_inverse`, by the lens' structured form where it has one
        (:meth:`sample_structured_inverse`), equal to rounding. Not masked by
        ``well_conditioned``. ``overwrite``: the result may be written over ``stokes`` (and is
        then ``stokes`` itself) when that is a writeable C-contiguous float64 array, which saves
        allocating (page-faulting) a new one. A lens without a transfer returns ``stokes``."""
        structured = self.sample_structured_inverse(superpixel)
        if structured is not None:
            out = None
            if (overwrite and isinstance(stokes, np.ndarray) and stokes.dtype == np.float64
                    and stokes.flags.c_contiguous and stokes.flags.writeable):
                out = stokes
            return structured.apply(stokes, out=out)
        calibration = self.sample_transfer_inverse(superpixel)
        if calibration is None:
            return stokes
        return apply_per_sample(calibration[0], stokes)


def apply_per_sample(T: NDArray, x: NDArray, chunk: int = 1 << 17) -> NDArray:
    """``T[..., i, j] @ x[..., j]`` for per-sample 3x3 matrices: a sum of coefficient planes in
    cache-sized chunks on the thread pool, several times faster than a batched matmul or einsum.
    ``T`` a view of a planar ``(3, 3, N)`` array."""
    shape = x.shape
    n = int(np.prod(shape[:-1]))
    planar = np.moveaxis(T.reshape(n, 3, 3), 0, -1)  # (3, 3, N), no copy for planar storage
    xf = x.reshape(n, 3)
    out = np.empty((n, 3))

    def work(i0: int, i1: int) -> None:
        xs = np.ascontiguousarray(xf[i0:i1].T)  # (3, chunk), stays in cache
        o = np.empty_like(xs)
        tmp = np.empty(i1 - i0)
        for r in range(3):
            np.multiply(planar[r, 0, i0:i1], xs[0], out=o[r])
            for j in (1, 2):
                np.multiply(planar[r, j, i0:i1], xs[j], out=tmp)
                o[r] += tmp
        out[i0:i1] = o.T

    map_chunks(work, n, chunk)
    return out.reshape(shape)
