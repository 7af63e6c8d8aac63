"""Fuzz target 1 (issue 18): camera description files. A mutated camera (dict, JSON or TOML
file, or bytes) ends in a Camera that works or in a PolnavError; nothing else."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from polnav.camera.camera import Camera
from polnav.camera.presets import default_catadioptric_spec, default_fisheye_spec, default_pinhole_spec
from polnav.camera.spec import MAX_PIXELS
from polnav.errors import PolnavError
from polnav.io import camera_to_dict, parse_camera, read_camera, read_camera_spec, write_camera
from test_fuzz_support import (  # noqa: F401  (fuzz_counts: the autouse fixture that writes the counts)
    attempt, check, fuzz, fuzz_counts, is_error, ok, stop, use, weird_value,
)

T = "camera"
SPECS = {"fisheye": default_fisheye_spec(612, 512), "pinhole": default_pinhole_spec(612, 512),
         "catadioptric": default_catadioptric_spec(128, 128)}
BASES = {k: camera_to_dict(s) for k, s in SPECS.items()}
#: keys of every model and level, to add where they do not belong
FOREIGN_KEYS = ["model", "width", "height", "K", "D", "fov_deg", "mirror", "index", "pixel_scale_m", "centre_px",
                "occlusion_radius_px", "polarizer", "bit_depth", "black_level", "R_body_camera", "sensor", "layout",
                "pattern_deg", "angles_deg", "shape", "R_m", "rim_m", "tmax_deg", "h_m", "e", "full_well_e",
                "read_noise_e", "extinction_ratio", "Model", "k", "", " "]
#: a frame of more pixels than this is beyond any sensor (and a pixel-ray table beyond memory)
#: compute the full pixel-ray table of accepted cameras up to this many pixels (cost)
RAYS_PIXELS = 128 * 128 * 2


def _paths(x, prefix=()):
    yield prefix
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _paths(v, prefix + (i,))


def _get(x, path):
    for p in path:
        x = x[p]
    return x


@st.composite
def mutated_camera(draw) -> dict:
    """A valid camera description with one to four mutations: a key dropped, a key added, a
    value replaced by any kind of value, an array reshaped, a number pushed out of range."""
    d = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    for _ in range(draw(st.integers(1, 4))):
        paths = list(_paths(d))
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["drop", "add", "replace", "replace", "append", "number", "wrap", "swap_model"]))
        parent = _get(d, path[:-1]) if path else None
        node = _get(d, path)
        if op == "drop" and path:
            del parent[path[-1]]
        elif op == "add" and isinstance(node, dict):
            node[draw(st.sampled_from(FOREIGN_KEYS) | st.text(max_size=6))] = draw(weird_value())
        elif op == "replace" and path:
            parent[path[-1]] = draw(weird_value())
        elif op == "append" and isinstance(node, list):
            node.append(draw(st.floats() | st.lists(st.floats(), max_size=3)))
        elif op == "number" and path and isinstance(node, (int, float)) and not isinstance(node, bool):
            parent[path[-1]] = draw(st.sampled_from([0, -1, 1, 2, 7, 17, 65536, 2**31, -node, 2 * node, node + 0.5,
                                                     1e9, -1e9, 1e-12, 359.9, 360, 90, 180]))
        elif op == "wrap" and path:
            parent[path[-1]] = draw(st.sampled_from([[node], {"value": node}, [node, node]]))
        elif op == "swap_model":
            d["model"] = draw(st.sampled_from(["fisheye", "pinhole", "catadioptric", "Fisheye", "kannala"]))
    return d


def _huge_int(exc: BaseException) -> str | None:
    """Known: a width/height beyond a float overflows in the spec's range check."""
    if isinstance(exc, OverflowError) and "int too large to convert to float" in str(exc):
        return "test_size_beyond_float_is_refused"
    return None


def check_camera_works(spec) -> None:
    """An accepted camera builds its lens, maps pixels to unit rays (or NaN outside its field of
    view) and back, and (when small) its whole pixel-ray table."""
    w, h = spec.width, spec.height
    check(T, isinstance(w, int) and isinstance(h, int) and w >= 1 and h >= 1, f"size {w!r}x{h!r}")
    check(T, w * h <= MAX_PIXELS, f"a {w}x{h} camera was accepted, beyond polnav's {MAX_PIXELS} pixels")
    lens = use(T, spec.lens)
    cam = use(T, Camera, spec)
    uv = np.array([[(w - 1) / 2, (h - 1) / 2], [0.0, 0.0], [w - 1.0, h - 1.0], [w / 3, h / 4]])
    rays = use(T, lens.pixel_to_ray, uv)
    check(T, rays.shape == (4, 3), f"pixel_to_ray shape {rays.shape}")
    for r in rays:
        check(T, np.all(np.isnan(r)) or (np.all(np.isfinite(r)) and abs(np.linalg.norm(r) - 1) < 1e-6),
              f"a ray neither unit nor NaN: {r}")
    good = rays[np.all(np.isfinite(rays), axis=1)]
    if len(good):
        back = use(T, lens.ray_to_pixel, good, inside_image=False)
        check(T, back.shape == (len(good), 2), f"ray_to_pixel shape {back.shape}")
    if w * h <= RAYS_PIXELS:
        pr = use(T, lambda: cam.pixel_rays)
        check(T, pr.shape == (h, w, 3), f"pixel_rays shape {pr.shape}")
        fin = np.isfinite(pr).all(-1)
        check(T, np.all(np.isnan(pr[~fin])), "pixel_rays partly NaN")


@fuzz(100)
@given(mutated_camera())
def test_fuzz_parse_camera(d):
    spec = attempt(T, parse_camera, d, source="fuzz.json", known=_huge_int)
    if stop(spec) and not is_error(spec):
        return
    if is_error(spec):
        check(T, str(spec.exc).startswith("fuzz.json: "), f"message without its source: {spec.exc}")
        return
    check_camera_works(spec)
    # a camera that was accepted writes and reads back the same
    again = use(T, parse_camera, camera_to_dict(spec))
    check(T, again == spec, "camera_to_dict/parse_camera round trip differs")
    ok(T)


def _toml(d: dict, table: str = "") -> str:
    """A small TOML writer for the valid base files (scalars, arrays, nested tables)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)
    lines, subs = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{k} = {val(v)}")
    out = ([f"[{table}]"] if table else []) + lines
    for k, v in subs:
        out.append(_toml(v, f"{table}.{k}" if table else k))
    return "\n".join(out) + "\n"


def _file_text(d: dict) -> str:
    return json.dumps(d, allow_nan=True)  # NaN / Infinity as Python writes them


@st.composite
def camera_file(draw) -> tuple[str, bytes]:
    """(suffix, bytes) of a camera file: a mutated JSON camera, or a valid one's text broken:
    cut, spliced with junk, emptied, replaced by random bytes, written as TOML (under either
    name), a BOM in front, a duplicated key."""
    kind = draw(st.sampled_from(["mutated", "cut", "splice", "empty", "bytes", "toml", "toml_mutated", "bom",
                                 "duplicate", "latin1", "json_in_toml"]))
    model = draw(st.sampled_from(sorted(BASES)))
    base = BASES[model]
    text = _file_text(base)
    suffix = draw(st.sampled_from([".json", ".json", ".JSON", ".toml", ".TOML", "", ".txt", ".cam"]))
    if kind == "mutated":
        return suffix if suffix not in (".toml", ".TOML") else ".json", _file_text(draw(mutated_camera())).encode()
    if kind == "cut":
        return suffix, text.encode()[: draw(st.integers(0, len(text) - 1))]
    if kind == "splice":
        i = draw(st.integers(0, len(text)))
        junk = draw(st.sampled_from(["{", "}", "[", "]", ",", ":", '"', "NaN", "-Infinity", "null", "\x00", "\\",
                                     "1e999", "\ufeff"]) | st.text(max_size=4))
        return suffix, (text[:i] + junk + text[i:]).encode("utf-8", "surrogatepass")
    if kind == "empty":
        return suffix, draw(st.sampled_from([b"", b" ", b"\n", b"{}", b"[]", b"null", b"0", b'"x"', b"[[[[[[[["]))
    if kind == "bytes":
        return suffix, draw(st.binary(max_size=300))
    if kind in ("toml", "toml_mutated"):
        t = _toml(base)
        if kind == "toml_mutated":
            i = draw(st.integers(0, len(t)))
            t = t[:i] + draw(st.sampled_from(["=", "[", "]]", "\n[x]\n", "nan", "inf", '"', "\n\n", "1979-05-27"])) + t[i:]
        return draw(st.sampled_from([".toml", ".json", ".toml"])), t.encode()
    if kind == "bom":
        return suffix, b"\xef\xbb\xbf" + text.encode()
    if kind == "duplicate":
        return ".json", text.replace('"width": ', '"width": 1, "width": ', 1).encode()
    if kind == "latin1":
        return ".json", text.replace('"fisheye"', '"fisheye\xe9"').replace('"pinhole"', '"pinhole\xe9"').replace(
            '"catadioptric"', '"catadioptric\xe9"').encode("latin-1")
    return ".toml", text.encode()  # JSON text in a .toml file


@fuzz(100)
@given(camera_file(), st.booleans())
def test_fuzz_read_camera_file(tmp_path_factory, f, as_camera):
    suffix, data = f
    path = tmp_path_factory.mktemp("cam") / f"camera{suffix}"
    path.write_bytes(data)
    r = attempt(T, read_camera if as_camera else read_camera_spec, path, known=_huge_int)
    if stop(r) and not is_error(r):
        return
    if is_error(r):
        check(T, str(r.exc).startswith(str(path)), f"message does not name the file: {r.exc}")
        return
    spec = r.spec if as_camera else r
    check_camera_works(spec)
    ok(T)


@fuzz(10)
@given(st.sampled_from(["missing", "folder", "fifo_like", "nested"]))
def test_fuzz_camera_path_kinds(tmp_path_factory, kind):
    d = tmp_path_factory.mktemp("campath")
    path = {"missing": d / "none.json", "folder": d, "fifo_like": d / "sub" / "x.json", "nested": d / "a.json" / "b"}[kind]
    if kind == "nested":
        (d / "a.json").write_text("{}")
    r = attempt(T, read_camera, path)
    check(T, is_error(r), f"read_camera({kind}) gave {r!r}")


@pytest.mark.parametrize("model", sorted(SPECS))
def test_written_cameras_read_back(tmp_path, model):
    """The fuzz bases are valid: write_camera / read_camera round trip."""
    p = tmp_path / "c.json"
    write_camera(SPECS[model], p)
    assert read_camera(p).spec == SPECS[model]


def test_huge_camera_is_refused():
    d = copy.deepcopy(BASES["catadioptric"])
    d["width"] = d["height"] = 2**20
    d["centre_px"] = [2**19, 2**19]
    try:
        spec = parse_camera(d)
    except Exception as exc:  # the fix: a PolnavError naming width/height
        assert type(exc).__name__ == "PolnavError"
        return
    Camera(spec).pixel_rays  # was: numpy's MemoryError (fixed in 722ad06: refused at parse)


def test_size_beyond_float_is_refused():
    d = copy.deepcopy(BASES["fisheye"])
    d["width"] = 10**400
    with pytest.raises(PolnavError, match="width"):
        parse_camera(d)
