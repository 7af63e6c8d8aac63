"""Camera description files (docs/conventions.md, "Camera description file") <-> the typed
camera specs of :mod:`polnav.camera.spec`, and :func:`read_camera` to a ready :class:`Camera`.

A JSON object (or a TOML table when the file name ends in ``.toml``) with the keys

======================  ========  ===============================================================
key                     required  meaning
======================  ========  ===============================================================
``model``               yes       ``"fisheye"`` (OpenCV fisheye / Kannala-Brandt), ``"pinhole"``
                                  (OpenCV radial-tangential) or ``"catadioptric"`` (a telecentric
                                  camera looking down the axis of a convex mirror, keys below)
``width``, ``height``   yes       raw frame size in pixels (even for ``dofp``)
``K``                   lens      ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in raw-frame pixels,
                                  ``fx, fy > 0``, no skew, principal point inside the image
``D``                   lens      fisheye ``[k1, k2, k3, k4]``; pinhole ``[]``,
                                  ``[k1, k2, p1, p2]`` or ``[k1, k2, p1, p2, k3]``
``polarizer``           yes       ``{"layout": "dofp", "pattern_deg": [[a, b], [c, d]]}`` (four
                                  distinct angles modulo 180; ``pattern_deg`` defaults to the Sony
                                  ``[[90, 45], [135, 0]]``) or ``{"layout": "stack",
                                  "angles_deg": [...]}`` (at least three distinct modulo 180)
``bit_depth``           no        8..16, default 8
``black_level``         no        integer in ``[0, 2**bit_depth - 1)``, default 0
``R_body_camera``       no        proper rotation, camera vectors to body; default looking up,
                                  ``[[1, 0, 0], [0, -1, 0], [0, 0, -1]]``
``fov_deg``             no        polnav extension: full field of view of the lens, degrees
                                  (0, 360); a circular fisheye's image circle. Default: as far as
                                  the distortion model is invertible
``sensor``              no        polnav extension: ``{"full_well_e": > 0, "read_noise_e": >= 0,
                                  "extinction_ratio": > 1}``, each optional, defaults as in
                                  :class:`~polnav.camera.sensor.SensorSpec`
======================  ========  ===============================================================

(``lens``: required for ``fisheye`` and ``pinhole``.) A ``catadioptric`` camera
(:mod:`polnav.camera.catadioptric`) has no ``K``, ``D`` or ``fov_deg`` (an error if given) and
instead

=========================  ========  ============================================================
key                        required  meaning
=========================  ========  ============================================================
``mirror``                 yes       ``{"shape": ..., parameters}``, metres and degrees, dome up:
                                     ``"spherical"`` ``R_m`` (sphere radius; optional ``rim_m``
                                     <= ``R_m``, default ``R_m``: a hemisphere), ``"uniform"``
                                     ``R_m`` (rim radius), ``tmax_deg`` (normal zenith angle at
                                     the rim, (0, 90)), ``"parabolic"`` ``R_m``, ``h_m`` (apex
                                     height), ``"hyperbolic"`` ``R_m``, ``h_m``, ``e`` (> 1, with
                                     ``R_m^2 > h_m^2 (e^2 - 1)``); no other keys
``index``                  yes       complex refractive index ``[n, k]`` (``n > 0``, ``k >= 0``),
                                     aluminium ``[1.44, 5.23]``
``pixel_scale_m``          yes       metres on the mirror's rim plane per pixel (> 0)
``centre_px``              yes       ``[cx, cy]``: the image of the mirror axis, inside the image
``occlusion_radius_px``    no        radius of the camera's own reflection (pixels, >= 0, below
                                     the rim's radius in pixels); default 5 % of that radius
``R_body_camera``          no        default identity: the camera looks down (camera x = body
                                     forward, z = body down)
=========================  ========  ============================================================

Unknown keys at any level are an error. Every problem is a :class:`PolnavError` whose message
starts with the file name (or the ``source`` given to :func:`parse_camera`) and says what was
wrong. Angles are degrees in files and stay degrees in the spec. This module checks the file's
structure (keys, types, shapes); each spec checks its values.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from polnav.camera.camera import Camera
from polnav.camera.polarizer import SONY_PATTERN_DEG, PolarizerSpec
from polnav.camera.sensor import SensorSpec
from polnav.camera.spec import CameraSpec, CatadioptricSpec, FisheyeSpec, PinholeSpec
from polnav.errors import PolnavError
from polnav.optics.mirror_spec import MIRROR_PARAMETERS, MIRROR_SHAPES, MirrorSpec

__all__ = ["camera_to_dict", "parse_camera", "read_camera", "read_camera_spec", "write_camera"]

_COMMON_KEYS = ("model", "width", "height", "polarizer", "bit_depth", "black_level", "R_body_camera", "sensor")
_LENS_KEYS = ("K", "D", "fov_deg")
_CATADIOPTRIC_KEYS = ("mirror", "index", "pixel_scale_m", "centre_px", "occlusion_radius_px")
_TOP_KEYS = _COMMON_KEYS[:3] + _LENS_KEYS[:2] + _COMMON_KEYS[3:] + _LENS_KEYS[2:] + _CATADIOPTRIC_KEYS
_REQUIRED = ("model", "width", "height", "K", "D", "polarizer")
_REQUIRED_CATADIOPTRIC = ("model", "width", "height", "mirror", "index", "pixel_scale_m", "centre_px", "polarizer")
_POLARIZER_KEYS = {"dofp": ("layout", "pattern_deg"), "stack": ("layout", "angles_deg")}
_SENSOR_KEYS = ("full_well_e", "read_noise_e", "extinction_ratio")
_SPECS: dict[str, type[CameraSpec]] = {"fisheye": FisheyeSpec, "pinhole": PinholeSpec, "catadioptric": CatadioptricSpec}
_MODELS = tuple(_SPECS)


def read_camera(path: str | os.PathLike) -> Camera:
    """The :class:`~polnav.camera.camera.Camera` a camera description file describes
    (:func:`read_camera_spec`)."""
    return Camera(read_camera_spec(path))


def read_camera_spec(path: str | os.PathLike) -> CameraSpec:
    """Read and validate a camera description file: TOML if the name ends in ``.toml``, JSON
    otherwise. Raises :class:`PolnavError` (message starting with the path) for an unreadable
    file, invalid JSON/TOML, or any invalid content."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise PolnavError(f"{source}: cannot read camera file: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise PolnavError(f"{source}: camera file is not UTF-8 text ({e.reason} at byte {e.start})") from None
    if Path(path).suffix.lower() == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise PolnavError(f"{source}: invalid TOML: {e}") from None
    else:
        data = _load_json(text, source)
    return parse_camera(data, source=source)


def parse_camera(mapping: Mapping[str, Any], source: str = "<dict>") -> CameraSpec:
    """Validate a camera description (the parsed file, a plain mapping) and build its typed
    spec (:class:`~polnav.camera.spec.FisheyeSpec`, :class:`~polnav.camera.spec.PinholeSpec` or
    :class:`~polnav.camera.spec.CatadioptricSpec`). ``source`` starts every error message."""
    p = _Parser(source)
    m = p.mapping(mapping, "", "camera description")
    p.keys(m, _TOP_KEYS, "")
    if "model" not in m:
        raise p.error(f"missing required key 'model' (required: {', '.join(_REQUIRED)})")
    model = m["model"]
    if not isinstance(model, str) or model not in _MODELS:
        raise p.error(f"model must be one of {', '.join(repr(x) for x in _MODELS)}, got {model!r}")
    cata = model == "catadioptric"
    own, foreign = (_CATADIOPTRIC_KEYS, _LENS_KEYS) if cata else (_LENS_KEYS, _CATADIOPTRIC_KEYS)
    for k in foreign:
        if k in m:
            raise p.error(f"key {k!r} does not apply to model {model!r} (its keys: "
                          f"{', '.join(_COMMON_KEYS[:3] + own + _COMMON_KEYS[3:])})")
    required = _REQUIRED_CATADIOPTRIC if cata else _REQUIRED
    for k in required:
        if k not in m:
            raise p.error(f"missing required key {k!r} (required for model {model!r}: {', '.join(required)})")

    common: dict[str, Any] = {
        "width": p.integer(m["width"], "width"),
        "height": p.integer(m["height"], "height"),
        "polarizer": p.polarizer(m["polarizer"]),
        "bit_depth": p.integer(m.get("bit_depth", 8), "bit_depth"),
        "black_level": p.integer(m.get("black_level", 0), "black_level"),
    }
    if "R_body_camera" in m:
        common["R_body_camera"] = p.array(m["R_body_camera"], "R_body_camera", (3, 3))
    if "sensor" in m:
        common["sensor"] = p.sensor(m["sensor"])
    if cata:
        idx = p.array(m["index"], "index", None)
        if idx.shape != (2,):
            raise p.error(f"index must be the complex refractive index [n, k] (two numbers), got shape {idx.shape}")
        if not (idx[0] > 0 and idx[1] >= 0):
            raise p.error(f"index [n, k] must have n > 0 and k >= 0 (k > 0 absorbing: a metal), got {idx.tolist()}")
        c = p.array(m["centre_px"], "centre_px", None)
        if c.shape != (2,):
            raise p.error(f"centre_px must be [cx, cy] (two numbers), got shape {c.shape}")
        own_fields = {
            "mirror": p.mirror(m["mirror"], complex(float(idx[0]), float(idx[1]))),
            "pixel_scale_m": p.number(m["pixel_scale_m"], "pixel_scale_m"),
            "centre_px": (float(c[0]), float(c[1])),
        }
        if "occlusion_radius_px" in m:
            own_fields["occlusion_radius_px"] = p.number(m["occlusion_radius_px"], "occlusion_radius_px")
    else:
        own_fields = {"K": p.array(m["K"], "K", (3, 3)), "D": p.array(m["D"], "D", None)}
        if "fov_deg" in m:
            own_fields["fov_deg"] = p.number(m["fov_deg"], "fov_deg")
    try:
        return _SPECS[model](**common, **own_fields)
    except PolnavError as e:
        raise p.error(str(e)) from None


def camera_to_dict(spec: CameraSpec) -> dict[str, Any]:
    """The camera description of ``spec`` as plain JSON-ready data (every key written, defaults
    included), such that ``parse_camera(camera_to_dict(spec)) == spec`` for a valid spec."""
    pol = spec.polarizer
    if pol.layout == "stack":
        pdict: dict[str, Any] = {"layout": "stack", "angles_deg": _plain(pol.angles_deg)}
    else:
        pattern = SONY_PATTERN_DEG if pol.pattern_deg is None else pol.pattern_deg
        pdict = {"layout": pol.layout, "pattern_deg": _plain(pattern)}
    out: dict[str, Any] = {
        "model": spec.model,
        "width": int(spec.width),
        "height": int(spec.height),
    }
    if isinstance(spec, CatadioptricSpec):
        mirror = spec.mirror
        mdict: dict[str, Any] = {"shape": mirror.shape}
        for k in MIRROR_PARAMETERS:
            if getattr(mirror, k) is not None:
                mdict[k] = float(getattr(mirror, k))
        index = complex(mirror.index)
        out.update({
            "mirror": mdict,
            "index": [float(index.real), float(index.imag)],
            "pixel_scale_m": float(spec.pixel_scale_m),
            "centre_px": _plain(spec.centre_px),
        })
        if spec.occlusion_radius_px is not None:
            out["occlusion_radius_px"] = float(spec.occlusion_radius_px)
    else:
        out.update({"K": _plain(spec.K), "D": _plain(spec.D)})
    out.update({
        "polarizer": pdict,
        "bit_depth": int(spec.bit_depth),
        "black_level": int(spec.black_level),
        "R_body_camera": _plain(spec.R_body_camera),
        "sensor": {
            "full_well_e": float(spec.sensor.full_well_e),
            "read_noise_e": float(spec.sensor.read_noise_e),
            "extinction_ratio": float(spec.sensor.extinction_ratio),
        },
    })
    if getattr(spec, "fov_deg", None) is not None:
        out["fov_deg"] = float(spec.fov_deg)
    return out


def write_camera(camera: Camera | CameraSpec, path: str | os.PathLike) -> None:
    """Write a camera (or its spec) as a JSON camera description file (one key a line) that
    :func:`read_camera` reads back to an equal spec."""
    source = str(path)
    spec = camera.spec if isinstance(camera, Camera) else camera
    if not isinstance(spec, CameraSpec):
        raise PolnavError(f"{source}: write_camera takes a Camera or a camera spec, got {type(camera).__name__}")
    data = camera_to_dict(spec)
    parse_camera(data, source=source)  # refuse to write a file we would not read back
    body = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in data.items())
    try:
        Path(path).write_text("{\n" + body + "\n}\n", encoding="utf-8")
    except OSError as e:
        raise PolnavError(f"{source}: cannot write camera file: {e.strerror or e}") from None


# -- parsing helpers ---------------------------------------------------------------------
def _load_json(text: str, source: str) -> Any:
    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in items:
            if k in out:
                raise PolnavError(f"{source}: duplicate key {k!r}")
            out[k] = v
        return out

    try:  # NaN / Infinity parse (as Python's json does) and fail the finiteness check of their key
        return json.loads(text, object_pairs_hook=pairs)
    except json.JSONDecodeError as e:
        raise PolnavError(f"{source}: invalid JSON at line {e.lineno} column {e.colno}: {e.msg}") from None


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


class _Parser:
    def __init__(self, source: str):
        self.source = source

    def error(self, msg: str) -> PolnavError:
        return PolnavError(f"{self.source}: {msg}")

    def mapping(self, x: Any, key: str, what: str) -> Mapping[str, Any]:
        if not isinstance(x, Mapping):
            where = f"{key} must be" if key else f"the {what} must be"
            raise self.error(f"{where} an object (a JSON object / TOML table), got {_kind(x)}")
        for k in x:
            if not isinstance(k, str):
                raise self.error(f"keys must be strings, got {k!r}" + (f" in {key}" if key else ""))
        return x

    def keys(self, m: Mapping[str, Any], allowed: Sequence[str], prefix: str, note: str = "") -> None:
        for k in m:
            if k not in allowed:
                name = f"{prefix}.{k}" if prefix else k
                where = f" in {prefix}" if prefix else ""
                raise self.error(f"unknown key {name!r}{note} (allowed{where}: {', '.join(allowed)})")

    def integer(self, x: Any, key: str, lo: int | None = None, hi: int | None = None) -> int:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
            raise self.error(f"{key} must be an integer, got {_kind(x)} {x!r}")
        x = int(x)
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            rng = f"in {lo}..{hi}" if hi is not None else f">= {lo}"
            raise self.error(f"{key} must be an integer {rng}, got {x}")
        return x

    def number(self, x: Any, key: str) -> float:
        if not _is_number(x):
            raise self.error(f"{key} must be a number, got {_kind(x)} {x!r}")
        x = self._float(x, key)
        if not math.isfinite(x):
            raise self.error(f"{key} must be finite, got {x}")
        return x

    def _float(self, x: Any, key: str) -> float:
        try:
            return float(x)
        except OverflowError:
            raise self.error(f"{key} has a number too large for a float: {x}") from None

    def array(self, x: Any, key: str, shape: tuple[int, ...] | None) -> np.ndarray:
        """A finite float64 array from nested lists of numbers (or a numeric numpy array)."""
        if isinstance(x, np.ndarray):
            if x.dtype.kind not in "iuf":
                raise self.error(f"{key} must hold numbers, got an array of {x.dtype}")
            a = np.array(x, dtype=np.float64)
        else:
            a = np.array(self._nested(x, key), dtype=np.float64)
        if shape is not None and a.shape != shape:
            want = "x".join(str(n) for n in shape)
            raise self.error(f"{key} must be {want}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise self.error(f"{key} must be finite, got {a.tolist()}")
        return a

    def _nested(self, x: Any, key: str) -> Any:
        if _is_number(x):
            return self._float(x, key)
        if isinstance(x, np.ndarray):
            return self.array(x, key, None).tolist()
        if isinstance(x, (list, tuple)):
            items = [self._nested(v, key) for v in x]
            depth = {_depth_shape(v) for v in items}
            if len(depth) > 1:
                raise self.error(f"{key} is ragged (rows of different lengths or nesting): {x!r}")
            return items
        raise self.error(f"{key} must be a list of numbers, found {_kind(x)} {x!r}")

    def polarizer(self, x: Any) -> PolarizerSpec:
        m = self.mapping(x, "polarizer", "polarizer")
        if "layout" not in m:
            raise self.error('missing required key "polarizer.layout" ("dofp" or "stack")')
        layout = m["layout"]
        if not isinstance(layout, str) or layout not in _POLARIZER_KEYS:
            raise self.error(f'polarizer.layout must be "dofp" or "stack", got {layout!r}')
        self.keys(m, _POLARIZER_KEYS[layout], "polarizer", note=f' for layout "{layout}"')
        if layout == "dofp":
            p = self.array(m.get("pattern_deg", SONY_PATTERN_DEG), "polarizer.pattern_deg", (2, 2))
            return self.build(PolarizerSpec, "dofp", pattern_deg=(tuple(p[0].tolist()), tuple(p[1].tolist())))
        if "angles_deg" not in m:
            raise self.error('missing required key "polarizer.angles_deg" for layout "stack"')
        a = self.array(m["angles_deg"], "polarizer.angles_deg", None)
        if a.ndim != 1:
            raise self.error(f"polarizer.angles_deg must be a flat list of angles, got shape {a.shape}")
        return self.build(PolarizerSpec, "stack", angles_deg=tuple(a.tolist()))

    def mirror(self, x: Any, index: complex) -> MirrorSpec:
        m = self.mapping(x, "mirror", "mirror")
        if "shape" not in m:
            raise self.error(f'missing required key "mirror.shape" (one of {", ".join(MIRROR_SHAPES)})')
        shape = m["shape"]
        if not isinstance(shape, str) or shape not in MIRROR_SHAPES:
            raise self.error(f"mirror.shape must be one of {', '.join(repr(k) for k in MIRROR_SHAPES)}, got {shape!r}")
        need = MIRROR_SHAPES[shape]
        allowed = ("shape",) + need["required"] + need["optional"]
        self.keys(m, allowed, "mirror", note=f' for a {shape} mirror')
        for k in need["required"]:
            if k not in m:
                raise self.error(f"missing required key 'mirror.{k}' for a {shape} mirror "
                                 f"(its keys: {', '.join(allowed)})")
        values = {k: self.number(m[k], f"mirror.{k}") for k in allowed[1:] if k in m}
        return self.build(MirrorSpec, shape, index=index, **values)

    def sensor(self, x: Any) -> SensorSpec:
        m = self.mapping(x, "sensor", "sensor")
        self.keys(m, _SENSOR_KEYS, "sensor")
        values = {k: self.number(m[k], f"sensor.{k}") for k in _SENSOR_KEYS if k in m}
        try:
            return SensorSpec(**values)
        except PolnavError as e:
            raise self.error(f"sensor.{e}") from None

    def build(self, cls: type, *args: Any, **kwargs: Any) -> Any:
        """``cls(*args, **kwargs)``, its PolnavError prefixed with the source."""
        try:
            return cls(*args, **kwargs)
        except PolnavError as e:
            raise self.error(str(e)) from None


def _depth_shape(v: Any) -> Any:
    if isinstance(v, list):
        return (len(v),) + (_depth_shape(v[0]) if v else ())
    return ()


def _kind(x: Any) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "a boolean"
    if _is_number(x):
        return "a number"
    if isinstance(x, str):
        return "a string"
    if x is None:
        return "null"
    if isinstance(x, Mapping):
        return "an object"
    if isinstance(x, (list, tuple, np.ndarray)):
        return "a list"
    return f"a {type(x).__name__}"


def _plain(x: Any) -> Any:
    """numpy arrays and tuples -> nested lists of Python floats."""
    return np.asarray(x, dtype=np.float64).tolist()
