"""Pictures a person would rather look at than read."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from polnav.camera.inverse import StokesImage
from polnav.errors import PolnavError

__all__ = ["aop_dop_image", "write_aop_dop_preview"]


def aop_dop_image(img: StokesImage, dop_full_scale: float = 0.8) -> NDArray[np.uint8]:
    """BGR picture of a Stokes image: hue = AoP (0..180 deg around the colour wheel, image
    frame), brightness = DoP (``dop_full_scale`` is white), black where invalid."""
    aop, dop = img.aop, img.dop
    hsv = np.zeros(aop.shape + (3,), np.uint8)
    ok = img.valid & np.isfinite(aop) & np.isfinite(dop)
    hsv[..., 0] = np.where(ok, np.rad2deg(np.nan_to_num(aop)) % 180, 0).astype(np.uint8)
    hsv[..., 1] = 255
    hsv[..., 2] = np.where(ok, np.clip(np.nan_to_num(dop) / dop_full_scale, 0, 1) * 255, 0).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def write_aop_dop_preview(img: StokesImage, path: str | Path) -> Path:
    """Write :func:`aop_dop_image` as a PNG."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), aop_dop_image(img)):
        raise PolnavError(f"{p}: could not write the preview")
    return p
