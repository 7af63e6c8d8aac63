"""Fuzz target 2 (issue 18): raw frame files. ``read_frame`` on PNG/TIFF of any dtype, channel
count, size and value range, cut or spliced files, random bytes, empty files, folders and wrong
names gives a frame of the camera's shape and dtype within its bit depth, or a PolnavError."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from polnav.io import read_frame
from test_fuzz_support import attempt, check, fuzz, fuzz_counts, is_error, ok  # noqa: F401

T = "frames"
W, H = 16, 12  # the camera the frames are read for (small: the fuzz is about the file, not the size)


@st.composite
def frame_file(draw) -> tuple[str, bytes | None, np.ndarray | None]:
    """(file name, bytes or None for "no file", the array written or None)."""
    kind = draw(st.sampled_from(["image", "image", "image", "cut", "splice", "bytes", "empty", "renamed"]))
    dtype = draw(st.sampled_from([np.uint8, np.uint16, np.float32, np.int32, np.int8, np.int16, np.float64]))
    channels = draw(st.sampled_from([None, 1, 2, 3, 4]))
    w = draw(st.sampled_from([W, W, W, 1, W + 2, H]))
    h = draw(st.sampled_from([H, H, H, 1, H - 2, W]))
    ext = draw(st.sampled_from([".png", ".tif", ".tiff", ".PNG", ".TIF"]))
    shape = (h, w) if channels is None else (h, w, channels)
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
    if info is not None:
        top = draw(st.sampled_from([info.max, 255, 4095, 1]))
        lo = draw(st.sampled_from([0, info.min]))
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        arr = rng.integers(lo, int(top) + 1, size=shape, dtype=np.int64).astype(dtype)
    else:
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        arr = (rng.random(shape) * draw(st.sampled_from([1.0, 255.0, 70000.0, -1.0]))).astype(dtype)
        if draw(st.booleans()):
            arr.flat[0] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    if kind == "bytes":
        return "f" + ext, draw(st.binary(max_size=400)), None
    if kind == "empty":
        return "f" + ext, b"", None
    ok_, buf = _encode(ext, arr)
    if not ok_:  # a combination the encoder refuses: write raw bytes under that name instead
        return "f" + ext, arr.tobytes()[:400], None
    data = buf
    if kind == "cut":
        data = data[: draw(st.integers(0, max(0, len(data) - 1)))]
    elif kind == "splice":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + draw(st.binary(min_size=1, max_size=16)) + data[i + draw(st.integers(0, 16)):]
    elif kind == "renamed":  # a real image under another image's name, or not an image name
        ext2 = draw(st.sampled_from([".png", ".tif", ".jpg", ".bmp", ".npy", "", ".png.gz", ".tif "]))
        return "f" + ext2, data, None
    # the encoders store other dtypes converted (floats to 8 bit...): compare only what is kept
    return "f" + ext, data, arr if kind == "image" and arr.dtype in (np.uint8, np.uint16) else None


def _encode(ext: str, arr: np.ndarray) -> tuple[bool, bytes]:
    try:
        good, buf = cv2.imencode(ext.lower(), arr)
    except cv2.error:
        return False, b""
    return bool(good), buf.tobytes() if good else b""


def check_frame(r, width: int, height: int, bit_depth: int, written: np.ndarray | None) -> None:
    want = np.uint8 if bit_depth <= 8 else np.uint16
    check(T, isinstance(r, np.ndarray), f"read_frame returned {type(r).__name__}")
    check(T, r.shape == (height, width), f"frame of shape {r.shape} for a {width}x{height} camera")
    check(T, r.dtype == want, f"{r.dtype} frame for a {bit_depth}-bit camera")
    check(T, int(r.max(initial=0)) <= (1 << bit_depth) - 1, f"value {int(r.max())} beyond {bit_depth} bits")
    if written is not None and written.ndim == 2:
        check(T, np.array_equal(r, written), "the frame read differs from the one written")


@fuzz(150)
@given(frame_file(), st.sampled_from([8, 8, 10, 12, 16]))
def test_fuzz_read_frame(tmp_path_factory, f, bit_depth):
    name, data, written = f
    d = tmp_path_factory.mktemp("frame")
    path = d / name
    path.write_bytes(data)
    r = attempt(T, read_frame, path, W, H, bit_depth)
    if is_error(r):
        return
    check_frame(r, W, H, bit_depth, written)
    ok(T)


@fuzz(20)
@given(st.sampled_from(["folder", "folder_png", "missing", "in_missing_dir", "under_file", "empty_name"]),
       st.sampled_from([".png", ".tif", ""]))
def test_fuzz_frame_paths(tmp_path_factory, kind, ext):
    d = tmp_path_factory.mktemp("fpath")
    if kind == "folder_png":
        (d / f"x{ext}").mkdir()
    if kind == "under_file":
        (d / "file.png").write_bytes(b"\x89PNG")
    path = {"folder": d, "folder_png": d / f"x{ext}", "missing": d / f"none{ext}",
            "in_missing_dir": d / "no" / f"x{ext}", "under_file": d / "file.png" / f"x{ext}",
            "empty_name": d / ext}[kind]
    r = attempt(T, read_frame, path, W, H, 8)
    check(T, is_error(r), f"read_frame({kind}{ext}) gave {type(r).__name__}")
