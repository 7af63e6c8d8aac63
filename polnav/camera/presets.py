"""Ready-made camera descriptions (:mod:`polnav.camera.spec`) for simulations, tests and
examples.

Both presets are a Sony IMX250MZR polarization sensor (2448 x 2048 pixels of 3.45 um, on-chip
DoFP mosaic in the Sony pattern ``[[90, 45], [135, 0]]`` deg, 8-bit output, black level 0)
looking straight up with the default mounting (``R_BODY_CAMERA_UP``: image +x along body
forward), behind

* :func:`default_fisheye_spec` -- a ~185 deg circular fisheye, f = 1.794 mm (520 px): the image
  circle (radius ~824 px at 92.5 deg off axis) fits inside the 2048 rows;
* :func:`default_pinhole_spec` -- a 4.2 mm lens, 90 deg horizontal field of view, mild barrel
  distortion.

Other resolutions (``width``, ``height``) are the same optics on a binned / decimated sensor:
the intrinsics scale with the pixel-centre origin, ``f' = s f``, ``c' = s (c + 0.5) - 0.5``.

:func:`default_catadioptric_spec` is the thesis' sensor instead (Shabayek 2012, ch. 4): a
telecentric 3-CCD polarization camera (FD-1665P class, one image per polarizer angle, 0/45/90
deg) looking down at a hemispherical aluminium mirror of radius 20 mm, mounted level looking
down (``R_body_camera`` = identity).
"""

from __future__ import annotations

import numpy as np

from polnav.camera.polarizer import PolarizerSpec
from polnav.camera.spec import CatadioptricSpec, FisheyeSpec, PinholeSpec
from polnav.errors import PolnavError
from polnav.optics.mirror_spec import MirrorSpec

__all__ = [
    "IMX250MZR_HEIGHT",
    "IMX250MZR_PIXEL_PITCH_M",
    "IMX250MZR_WIDTH",
    "default_catadioptric_spec",
    "default_fisheye_spec",
    "default_pinhole_spec",
]

IMX250MZR_WIDTH = 2448
IMX250MZR_HEIGHT = 2048
IMX250MZR_PIXEL_PITCH_M = 3.45e-6

#: Fisheye focal length at full resolution, pixels (1.794 mm / 3.45 um).
FISHEYE_F_PX = 520.0
#: Kannala-Brandt ``[k1, k2, k3, k4]``: a few per cent of compression toward the rim, typical of
#: calibrated ~185 deg M12 fisheyes; increasing up to 180 deg off axis.
FISHEYE_D = (-0.01, 0.002, -0.0004, 0.00003)
#: Full field of view of the fisheye (its image circle), degrees.
FISHEYE_FOV_DEG = 185.0
#: Pinhole focal length at full resolution, pixels: 90 deg horizontal field of view.
PINHOLE_F_PX = 1224.0  # (2448 / 2) / tan(45 deg)
#: ``[k1, k2, p1, p2, k3]``: mild barrel distortion, small decentring.
PINHOLE_D = (-0.05, 0.02, 0.0002, -0.0001, -0.004)
#: Catadioptric preset: hemispherical aluminium mirror radius (metres) ...
CATADIOPTRIC_MIRROR_R_M = 0.020
#: ... imaged by the telecentric camera at this many metres per pixel on a 1024-pixel square
#: frame: the rim's radius is 476 px, the mirror fills 93 % of the frame's height.
CATADIOPTRIC_PIXEL_SCALE_M = 4.2e-5
#: Complex refractive index of the mirror (aluminium, thesis ch. 4).
CATADIOPTRIC_INDEX = 1.44 + 5.23j


def default_fisheye_spec(width: int = IMX250MZR_WIDTH, height: int = IMX250MZR_HEIGHT, bit_depth: int = 8) -> FisheyeSpec:
    """IMX250MZR behind a ~185 deg circular fisheye, looking up (default mounting).

    ``width x height`` must be the full 2448 x 2048 frame scaled by one factor (binning /
    decimation, e.g. 1224 x 1024, 612 x 512), even in both directions (DoFP mosaic).
    """
    K = _camera_matrix(FISHEYE_F_PX, width, height)
    return FisheyeSpec(width, height, K, np.array(FISHEYE_D), fov_deg=FISHEYE_FOV_DEG, bit_depth=bit_depth)


def default_pinhole_spec(width: int = IMX250MZR_WIDTH, height: int = IMX250MZR_HEIGHT, bit_depth: int = 8) -> PinholeSpec:
    """IMX250MZR behind a 4.2 mm lens with a 90 deg horizontal field of view (about 78 deg
    vertical), looking up (default mounting). Sizes as for :func:`default_fisheye_spec`."""
    K = _camera_matrix(PINHOLE_F_PX, width, height)
    return PinholeSpec(width, height, K, np.array(PINHOLE_D), bit_depth=bit_depth)


def _camera_matrix(f_px: float, width: int, height: int) -> np.ndarray:
    """``K`` of the full-frame optics scaled to ``width x height``, centred."""
    for name, x in (("width", width), ("height", height)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 2 or x % 2:
            raise PolnavError(f"preset {name} must be a positive even integer (DoFP mosaic), got {x!r}")
    if width * IMX250MZR_HEIGHT != height * IMX250MZR_WIDTH:
        raise PolnavError(
            f"preset size {width}x{height} is not the {IMX250MZR_WIDTH}x{IMX250MZR_HEIGHT} sensor scaled by one "
            "factor (binning keeps the aspect ratio)"
        )
    s = width / IMX250MZR_WIDTH
    cx = s * (IMX250MZR_WIDTH - 1) / 2 + 0.5 * s - 0.5  # = (width - 1) / 2: centred optics
    cy = s * (IMX250MZR_HEIGHT - 1) / 2 + 0.5 * s - 0.5
    return np.array([[s * f_px, 0.0, cx], [0.0, s * f_px, cy], [0.0, 0.0, 1.0]])


def default_catadioptric_spec(width: int = 1024, height: int = 1024, bit_depth: int = 8,
                              angles_deg: tuple[float, ...] = (0.0, 45.0, 90.0)) -> CatadioptricSpec:
    """The thesis' catadioptric sensor: a telecentric polarization camera with one image per
    polarizer angle (``angles_deg``, default 0/45/90 deg as the FD-1665P 3-CCD camera; 0/60/120
    also), ``bit_depth`` bits, looking down (``R_body_camera`` = identity) at a hemispherical
    aluminium mirror of radius 20 mm (:data:`CATADIOPTRIC_MIRROR_R_M`) centred in the frame,
    whose rim spans 93 % of the frame's smaller side (``pixel_scale_m`` = 4.2e-5 m at 1024
    pixels, scaled with it); the camera's own reflection hides the central 5 % of the rim radius.

    ``width``, ``height``: any frame of at least 16 x 16 pixels (e.g. the FD-1665P's 1392 x 1040).
    """
    for name, x in (("width", width), ("height", height)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 16:
            raise PolnavError(f"preset {name} must be an integer of at least 16 pixels, got {x!r}")
    scale = CATADIOPTRIC_PIXEL_SCALE_M * 1024 / min(int(width), int(height))
    return CatadioptricSpec(
        width, height,
        mirror=MirrorSpec(shape="spherical", R_m=CATADIOPTRIC_MIRROR_R_M, index=CATADIOPTRIC_INDEX),
        pixel_scale_m=scale,
        centre_px=((width - 1) / 2, (height - 1) / 2),
        polarizer=PolarizerSpec(layout="stack", angles_deg=tuple(float(a) for a in angles_deg)),
        bit_depth=bit_depth,
    )
