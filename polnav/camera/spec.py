"""Typed camera descriptions (docs/conventions.md, "Camera description file"): one frozen
dataclass per model, each checking itself and building its lens.

* :class:`CameraSpec` -- what every model has: size, polarizer, bit depth, black level,
  mounting ``R_body_camera`` (camera vectors to body) and sensor.
* :class:`FisheyeSpec`, :class:`PinholeSpec` -- an OpenCV lens: ``K`` in pixels of the raw
  frame as stored (mosaic included), ``D``, an optional full field of view ``fov_deg``.
* :class:`CatadioptricSpec` -- the thesis' sensor: a telecentric camera looking down the axis
  of a convex mirror (:class:`~polnav.camera.catadioptric.CatadioptricLens`).

Every problem is a :class:`~polnav.errors.PolnavError` that names the field. Array fields are
stored as read-only float64 arrays. Reading and writing files is :mod:`polnav.io.camera_file`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from polnav.camera._arrays import readonly
from polnav.checks import number
from polnav.camera.catadioptric import CatadioptricLens
from polnav.camera.fisheye import FisheyeLens
from polnav.camera.lens import LensModel, check_camera_matrix
from polnav.camera.pinhole import PinholeLens
from polnav.camera.polarizer import PolarizerSpec
from polnav.camera.sensor import SensorSpec
from polnav.errors import PolnavError
from polnav.geometry import R_BODY_CAMERA_UP, check_rotation
from polnav.optics.mirror_spec import MirrorSpec
from polnav.optics.mirrors import mirror_from_spec

__all__ = ["MAX_PIXELS", "CameraSpec", "CatadioptricSpec", "FisheyeSpec", "LensSpec", "PinholeSpec"]

#: The largest camera polnav takes: the rays, axes and sample maps of a camera cost about
#: ``BYTES_PER_PIXEL`` each pixel, so 50 Mpx is about 10 GB (today's polarization sensors are 5 to
#: 12 Mpx).
MAX_PIXELS = 50_000_000
MAX_SIDE_PX = 32768
BYTES_PER_PIXEL = 200


@dataclass(frozen=True, eq=False)
class CameraSpec:
    """The fields every camera model has (abstract: use a subclass). ``bit_depth`` in 8..16,
    ``black_level`` in ``[0, 2^bit_depth - 1)``, ``R_body_camera`` a proper rotation; a
    ``dofp`` polarizer needs an even ``width`` and ``height``."""

    #: The camera file's ``model`` value of this class.
    model: ClassVar[str] = ""

    width: int
    height: int
    polarizer: PolarizerSpec = field(default_factory=PolarizerSpec, kw_only=True)
    bit_depth: int = field(default=8, kw_only=True)
    black_level: int = field(default=0, kw_only=True)
    R_body_camera: NDArray[np.float64] = field(default_factory=lambda: R_BODY_CAMERA_UP.copy(), kw_only=True)
    sensor: SensorSpec = field(default_factory=SensorSpec, kw_only=True)

    def __post_init__(self) -> None:
        if not self.model:
            raise PolnavError("CameraSpec is abstract: use FisheyeSpec, PinholeSpec or CatadioptricSpec")
        width = _integer(self.width, "width", lo=1, hi=MAX_SIDE_PX)
        height = _integer(self.height, "height", lo=1, hi=MAX_SIDE_PX)
        if width * height > MAX_PIXELS:
            raise PolnavError(f"a {width}x{height} camera has {width * height / 1e6:.0f} Mpx; polnav holds at most "
                              f"{MAX_PIXELS / 1e6:.0f} Mpx (its ray maps take about "
                              f"{width * height * BYTES_PER_PIXEL / 1e9:.0f} GB)")
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "height", height)
        if not isinstance(self.polarizer, PolarizerSpec):
            raise PolnavError(f"polarizer must be a PolarizerSpec, got {type(self.polarizer).__name__}")
        if self.polarizer.layout == "dofp":
            for name, x in (("width", width), ("height", height)):
                if x % 2:
                    raise PolnavError(f"{name} must be even for a dofp polarizer (2x2 mosaic cells), got {x}")
        bit_depth = _integer(self.bit_depth, "bit_depth", lo=8, hi=16)
        object.__setattr__(self, "bit_depth", bit_depth)
        top = 2**bit_depth - 1
        black_level = _integer(self.black_level, "black_level")
        if not 0 <= black_level < top:
            raise PolnavError(f"black_level must be in [0, {top}) for bit_depth {bit_depth}, got {black_level}")
        object.__setattr__(self, "black_level", black_level)
        object.__setattr__(self, "R_body_camera", readonly(np.array(check_rotation(self.R_body_camera, "R_body_camera"))))
        if not isinstance(self.sensor, SensorSpec):
            raise PolnavError(f"sensor must be a SensorSpec, got {type(self.sensor).__name__}")

    def lens(self) -> LensModel:
        """The lens model this description builds."""
        raise NotImplementedError

    def __eq__(self, other: object) -> bool:
        """Field-wise equality; array fields compare by shape and value."""
        if other.__class__ is not self.__class__:
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class LensSpec(CameraSpec):
    """A lens camera (abstract): ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (pixels of the
    raw frame as stored, principal point inside the image), distortion ``D``, and
    ``fov_deg``, the full field of view in degrees (0, 360) that limits the valid rays to
    ``fov_deg / 2`` off the optical axis (None: as far as the distortion model is invertible)."""

    K: NDArray[np.float64]
    D: NDArray[np.float64]
    fov_deg: float | None = None

    #: Allowed lengths of ``D``.
    D_LENGTHS: ClassVar[tuple[int, ...]] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        K = check_camera_matrix(self.K)
        cx, cy = K[0, 2], K[1, 2]
        if not (-0.5 <= cx <= self.width - 0.5 and -0.5 <= cy <= self.height - 0.5):
            raise PolnavError(
                f"K principal point (cx, cy) = ({cx}, {cy}) lies outside the {self.width}x{self.height} image "
                "(is K in the pixel units of the raw frame as stored?)"
            )
        object.__setattr__(self, "K", readonly(K))
        D = np.array(self.D, dtype=np.float64)
        if D.ndim != 1 or D.size not in self.D_LENGTHS:
            n = " or ".join(str(x) for x in self.D_LENGTHS)
            shape = f"{D.size} numbers" if D.ndim == 1 else f"shape {D.shape}"
            raise PolnavError(f"D must be a list of {n} numbers for model {self.model!r}, got {shape}")
        if not np.all(np.isfinite(D)):
            raise PolnavError(f"D must be finite, got {D.tolist()}")
        object.__setattr__(self, "D", readonly(D))
        if self.fov_deg is not None:
            fov = number(self.fov_deg, "fov_deg")
            if not 0 < fov < 360:
                raise PolnavError(f"fov_deg must be in (0, 360) degrees, got {fov}")
            object.__setattr__(self, "fov_deg", fov)

    @property
    def max_theta_rad(self) -> float | None:
        """Half of ``fov_deg`` in radians, or None."""
        return None if self.fov_deg is None else float(np.deg2rad(self.fov_deg) / 2)


@dataclass(frozen=True, eq=False)
class FisheyeSpec(LensSpec):
    """An OpenCV fisheye / Kannala-Brandt lens, ``D = [k1, k2, k3, k4]``."""

    model: ClassVar[str] = "fisheye"
    D_LENGTHS: ClassVar[tuple[int, ...]] = (4,)

    def lens(self) -> FisheyeLens:
        return FisheyeLens(self.K, self.D, self.width, self.height, max_theta_rad=self.max_theta_rad)


@dataclass(frozen=True, eq=False)
class PinholeSpec(LensSpec):
    """An OpenCV pinhole lens, ``D = [k1, k2, p1, p2, k3]``, ``[k1, k2, p1, p2]`` or ``[]``;
    ``fov_deg`` below 180."""

    model: ClassVar[str] = "pinhole"
    D_LENGTHS: ClassVar[tuple[int, ...]] = (0, 4, 5)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.fov_deg is not None and self.fov_deg >= 180:
            raise PolnavError(f"fov_deg must be below 180 degrees for a pinhole lens, got {self.fov_deg}")

    def lens(self) -> PinholeLens:
        return PinholeLens(self.K, self.D, self.width, self.height, max_theta_rad=self.max_theta_rad)


@dataclass(frozen=True, eq=False)
class CatadioptricSpec(CameraSpec):
    """A telecentric camera looking down the axis of a convex mirror: ``mirror`` (shape,
    parameters, complex index), ``pixel_scale_m`` (metres on the mirror's rim plane per pixel,
    > 0), ``centre_px`` ``(cx, cy)`` the image of the mirror axis (inside the image) and
    ``occlusion_radius_px``, the radius of the camera's own reflection at the centre (in
    ``[0, rim radius in pixels)``; None: 5 % of that radius). Its natural mounting looks down:
    ``R_body_camera`` defaults to the identity."""

    model: ClassVar[str] = "catadioptric"

    mirror: MirrorSpec
    pixel_scale_m: float
    centre_px: tuple[float, float]
    occlusion_radius_px: float | None = None
    R_body_camera: NDArray[np.float64] = field(default_factory=lambda: np.eye(3), kw_only=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.mirror, MirrorSpec):
            raise PolnavError(f"mirror must be a MirrorSpec, got {type(self.mirror).__name__}")
        try:
            mirror_from_spec(self.mirror)
        except PolnavError as e:
            raise PolnavError(f"mirror: {e}") from None
        lens = self.lens()  # checks centre_px, pixel_scale_m and occlusion_radius_px
        cx, cy = lens.centre_px
        if not (-0.5 <= cx <= self.width - 0.5 and -0.5 <= cy <= self.height - 0.5):
            raise PolnavError(f"centre_px ({cx}, {cy}) lies outside the {self.width}x{self.height} image")
        object.__setattr__(self, "centre_px", (cx, cy))
        object.__setattr__(self, "pixel_scale_m", lens.pixel_scale_m)
        if self.occlusion_radius_px is not None:
            object.__setattr__(self, "occlusion_radius_px", lens.occlusion_radius_px)

    def lens(self) -> CatadioptricLens:
        return CatadioptricLens(mirror_from_spec(self.mirror), self.width, self.height, self.centre_px,
                                self.pixel_scale_m, index=self.mirror.index,
                                occlusion_radius_px=self.occlusion_radius_px)


def _integer(x: object, name: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise PolnavError(f"{name} must be an integer, got {x!r}")
    x = int(x)
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        rng = f"in {lo}..{hi}" if hi is not None else f">= {lo}"
        raise PolnavError(f"{name} must be an integer {rng}, got {x}")
    return x
