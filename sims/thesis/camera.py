"""The camera the thesis reproductions simulate. See :mod:`sims.thesis`."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.presets import FISHEYE_F_PX, default_fisheye_spec
from polnav.camera.spec import PolarizerSpec
from polnav.errors import PolnavError

__all__ = ["thesis_simulation_camera"]


def thesis_simulation_camera(size: int = 128, bit_depth: int = 16) -> Camera:
    """The camera the reproductions simulate (our choice, the thesis' simulated images being
    plain ``size x size`` zenith-looking views): ``size x size`` pixels behind polnav's fisheye
    (:func:`~polnav.camera.presets.default_fisheye_spec` optics at 512 rows, scaled so 90 deg
    off axis lands at ``0.8 * size / 2`` px from the centre), one image per polarizer angle
    0/45/90 deg (the thesis' 3-CCD camera), ``bit_depth`` bits, looking up with the default
    mounting (image +x along body forward). Returns a :class:`~polnav.camera.camera.Camera`."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 16:
        raise PolnavError(f"size must be an integer of at least 16 pixels, got {size!r}")
    f = FISHEYE_F_PX / 4 * size / 512  # the 612 x 512 preset's focal length, scaled
    K = np.array([[f, 0.0, (size - 1) / 2], [0.0, f, (size - 1) / 2], [0.0, 0.0, 1.0]])
    spec = replace(default_fisheye_spec(612, 512), width=int(size), height=int(size), K=K, bit_depth=int(bit_depth),
                   polarizer=PolarizerSpec(layout="stack", pattern_deg=None, angles_deg=(0.0, 45.0, 90.0)))
    return Camera(spec)
