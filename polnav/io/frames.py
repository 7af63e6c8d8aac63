"""Raw frame files: PNG or TIFF, single channel, 8 or 16 bit (docs/conventions.md).

Pixel values are the camera's digital numbers at its bit depth, LSB-aligned: a 12-bit camera
stores 0..4095 in a 16-bit file. A stack camera stores one file per polarizer angle, named
``<stem>_<angle>deg<suffix>`` (:func:`stack_paths`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

__all__ = ["FRAME_SUFFIXES", "read_frame", "stack_paths", "write_frame"]

FRAME_SUFFIXES = (".png", ".tif", ".tiff")


def _check_suffix(path: Path) -> None:
    if path.suffix.lower() not in FRAME_SUFFIXES:
        raise PolnavError(f"{path}: frames are PNG or TIFF ({', '.join(FRAME_SUFFIXES)}), not {path.suffix!r}")


def stack_paths(path: str | Path, angles_deg: Iterable[float]) -> list[Path]:
    """One file name per polarizer angle: ``sky.png`` -> ``sky_0deg.png``, ``sky_45deg.png``..."""
    p = Path(path)
    if not p.name or p.name in (".", ".."):
        raise PolnavError(f"{str(path)!r}: a stack camera's frame needs a file name (the files are <stem>_<angle>deg)")
    return [p.with_name(f"{p.stem}_{float(a):g}deg{p.suffix}") for a in angles_deg]


def write_frame(path: str | Path, frame: NDArray) -> Path:
    """Write a single-channel ``uint8`` or ``uint16`` frame losslessly."""
    p = Path(path)
    _check_suffix(p)
    if frame.ndim != 2 or frame.dtype not in (np.uint8, np.uint16):
        raise PolnavError(f"{p}: a frame is a 2-D uint8 or uint16 array, got {frame.dtype} {frame.shape}")
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), frame):
        raise PolnavError(f"{p}: could not write the frame")
    return p


def read_frame(path: str | Path, width: int, height: int, bit_depth: int) -> NDArray:
    """Read a raw frame and check it against the camera: size, single channel, container depth
    (8-bit cameras in 8-bit files, deeper ones in 16-bit files) and values within the bit depth.
    """
    p = Path(path)
    _check_suffix(p)
    if p.is_dir():
        raise PolnavError(f"{p}: is a folder, not a frame file")
    if not p.is_file():
        raise PolnavError(f"{p}: no such frame file")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise PolnavError(f"{p}: not a readable PNG/TIFF image")
    if img.ndim != 2:
        raise PolnavError(f"{p}: expected a single-channel frame, got {img.shape[2]} channels")
    if img.shape != (height, width):
        raise PolnavError(f"{p}: frame is {img.shape[1]}x{img.shape[0]}, the camera is {width}x{height}")
    want = np.uint8 if bit_depth <= 8 else np.uint16
    if img.dtype != want:
        raise PolnavError(f"{p}: {img.dtype} frame for a {bit_depth}-bit camera (expected {np.dtype(want).name})")
    top = int(img.max())
    if top > (1 << bit_depth) - 1:
        raise PolnavError(
            f"{p}: pixel value {top} exceeds the camera's {bit_depth}-bit range "
            "(polnav expects LSB-aligned values; shift MSB-aligned frames right first)"
        )
    return img
