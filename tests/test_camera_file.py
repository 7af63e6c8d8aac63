"""Camera description files (polnav.io.camera_file): round trips, TOML, and one PolnavError with
a message naming the file and the key for every kind of bad input."""

from __future__ import annotations

import copy
from dataclasses import replace
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polnav.camera.presets import (
    default_catadioptric_spec,
    default_fisheye_spec,
    default_pinhole_spec,
)
from polnav.camera.polarizer import PolarizerSpec
from polnav.camera.sensor import SensorSpec
from polnav.camera.camera import Camera
from polnav.camera.spec import CatadioptricSpec, FisheyeSpec, PinholeSpec
from polnav.errors import PolnavError
from polnav.geometry import R_BODY_CAMERA_UP, euler_zyx_to_matrix
from polnav.io.camera_file import camera_to_dict, parse_camera, read_camera, read_camera_spec, write_camera
from polnav.optics.mirror_spec import MirrorSpec


def minimal() -> dict:
    """The docs/conventions.md example, with numbers."""
    return {
        "model": "fisheye",
        "width": 2448,
        "height": 2048,
        "K": [[520.0, 0, 1223.5], [0, 520.0, 1023.5], [0, 0, 1]],
        "D": [-0.01, 0.002, -0.0004, 0.00003],
        "polarizer": {"layout": "dofp", "pattern_deg": [[90, 45], [135, 0]]},
    }


def stack_spec() -> PinholeSpec:
    return PinholeSpec(
        width=641,
        height=479,
        K=np.array([[800.0, 0, 320.2], [0, 801.5, 239.7], [0, 0, 1]]),
        D=np.array([-0.1, 0.02, 0.001, -0.0005]),
        polarizer=PolarizerSpec(layout="stack", pattern_deg=None, angles_deg=(0.0, 60.0, 120.0)),
        bit_depth=12,
        black_level=240,
        R_body_camera=euler_zyx_to_matrix(0.1, -0.2, 0.3) @ R_BODY_CAMERA_UP,
        sensor=SensorSpec(full_well_e=20000.0, read_noise_e=1.5, extinction_ratio=150.0),
    )


# -- round trips ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "spec",
    [default_fisheye_spec(), default_fisheye_spec(612, 512), default_pinhole_spec(1224, 1024), stack_spec()],
    ids=["fisheye", "fisheye-612", "pinhole", "stack"],
)
def test_dict_and_file_round_trip(spec, tmp_path):
    assert parse_camera(camera_to_dict(spec)) == spec
    json.dumps(camera_to_dict(spec))  # plain data
    path = tmp_path / "cam.json"
    write_camera(spec, path)
    back = read_camera_spec(path)
    assert back == spec
    assert isinstance(back.width, int) and back.K.dtype == np.float64
    assert not back.K.flags.writeable and not back.R_body_camera.flags.writeable


def test_defaults_fill_optional_keys():
    spec = parse_camera(minimal())
    assert spec.bit_depth == 8 and spec.black_level == 0
    np.testing.assert_array_equal(spec.R_body_camera, R_BODY_CAMERA_UP)
    assert spec.sensor == SensorSpec()
    assert spec.polarizer == PolarizerSpec(layout="dofp", pattern_deg=((90.0, 45.0), (135.0, 0.0)))
    d = minimal()
    d["polarizer"] = {"layout": "dofp"}  # the Sony pattern by default
    assert parse_camera(d).polarizer == spec.polarizer
    d = minimal()
    d["sensor"] = {"read_noise_e": 4}
    assert parse_camera(d).sensor == SensorSpec(read_noise_e=4.0)


def test_toml_is_accepted(tmp_path):
    path = tmp_path / "cam.toml"
    path.write_text(
        """
model = "pinhole"
width = 1224
height = 1024
K = [[612.0, 0, 611.5], [0, 612.0, 511.5], [0, 0, 1]]
D = [-0.05, 0.02, 0.0002, -0.0001, -0.004]
bit_depth = 12
black_level = 64
R_body_camera = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]

[polarizer]
layout = "dofp"
pattern_deg = [[90, 45], [135, 0]]

[sensor]
full_well_e = 10500
"""
    )
    spec = read_camera_spec(path)
    assert spec == PinholeSpec(
        width=1224,
        height=1024,
        K=default_pinhole_spec(1224, 1024).K,
        D=default_pinhole_spec(1224, 1024).D,
        bit_depth=12,
        black_level=64,
    )
    bad = tmp_path / "bad.toml"
    bad.write_text('model = "pinhole"\nwidth = \n')
    with pytest.raises(PolnavError, match=r"bad\.toml: invalid TOML"):
        read_camera_spec(bad)


# -- errors --------------------------------------------------------------------------------
def mutate(path: tuple, value=None, delete: bool = False):
    def f(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        if delete:
            del node[path[-1]]
        else:
            node[path[-1]] = value
        return d

    return f


CASES = {
    # name: (mutation, words the message must contain)
    "unknown top key": (mutate(("focal",), 1.8), ["unknown key 'focal'", "allowed", "R_body_camera"]),
    "unknown polarizer key": (mutate(("polarizer", "angle"), 3), ["'polarizer.angle'", "pattern_deg"]),
    "angles for dofp": (mutate(("polarizer", "angles_deg"), [0, 60, 120]), ["'polarizer.angles_deg'", "dofp"]),
    "unknown sensor key": (mutate(("sensor",), {"gain": 2}), ["'sensor.gain'", "read_noise_e"]),
    "missing model": (mutate(("model",), delete=True), ["missing required key 'model'"]),
    "missing K": (mutate(("K",), delete=True), ["missing required key 'K'"]),
    "missing D": (mutate(("D",), delete=True), ["missing required key 'D'"]),
    "missing polarizer": (mutate(("polarizer",), delete=True), ["missing required key 'polarizer'"]),
    "missing width": (mutate(("width",), delete=True), ["missing required key 'width'"]),
    "missing layout": (mutate(("polarizer",), {"pattern_deg": [[0, 45], [90, 135]]}), ["polarizer.layout"]),
    "bad model": (mutate(("model",), "orthographic"), ["model", "fisheye", "pinhole", "orthographic"]),
    "catadioptric with K": (mutate(("model",), "catadioptric"), ["key 'K'", "model 'catadioptric'", "mirror"]),
    "mirror on a lens": (mutate(("mirror",), {"shape": "spherical", "R_m": 0.02}), ["key 'mirror'", "'fisheye'"]),
    "model not a string": (mutate(("model",), 3), ["model"]),
    "width float": (mutate(("width",), 2448.0), ["width", "integer"]),
    "width bool": (mutate(("width",), True), ["width", "integer"]),
    "height zero": (mutate(("height",), 0), ["height"]),
    "odd width dofp": (mutate(("width",), 2447), ["width", "even", "dofp"]),
    "odd height dofp": (mutate(("height",), 2047), ["height", "even"]),
    "K shape": (mutate(("K",), [[520, 0, 1223.5], [0, 520, 1023.5]]), ["K", "3x3", "(2, 3)"]),
    "K ragged": (mutate(("K",), [[520, 0, 1223.5], [0, 520], [0, 0, 1]]), ["K", "ragged"]),
    "K string": (mutate(("K",), "eye(3)"), ["K", "list of numbers"]),
    "K entry string": (mutate(("K", 0, 0), "520"), ["K", "'520'"]),
    "K last row": (mutate(("K", 2), [0, 0, 2]), ["K", "[0, 0, 1]"]),
    "K negative f": (mutate(("K", 1, 1), -520.0), ["fy", "positive"]),
    "K skew": (mutate(("K", 0, 1), 0.5), ["skew"]),
    "K principal point": (mutate(("K", 0, 2), 3000.0), ["principal point", "outside"]),
    "D short fisheye": (mutate(("D",), [0.1, 0.0, 0.0]), ["D", "4 numbers", "fisheye", "got 3"]),
    "D nested": (mutate(("D",), [[0.1, 0.0], [0.0, 0.0]]), ["D", "(2, 2)"]),
    "D null": (mutate(("D",), None), ["D", "null"]),
    "D not finite": (mutate(("D", 0), float("nan")), ["D", "finite"]),
    "polarizer not object": (mutate(("polarizer",), "dofp"), ["polarizer", "object"]),
    "bad layout": (mutate(("polarizer", "layout"), "mosaic"), ["polarizer.layout", "mosaic"]),
    "pattern shape": (mutate(("polarizer", "pattern_deg"), [0, 45, 90, 135]), ["pattern_deg", "2x2"]),
    "pattern repeats": (mutate(("polarizer", "pattern_deg"), [[90, 45], [135, 90]]), ["pattern_deg", "4 distinct"]),
    "pattern repeats mod 180": (mutate(("polarizer", "pattern_deg"), [[0, 45], [90, 180]]), ["pattern_deg", "distinct"]),
    "stack few angles": (
        mutate(("polarizer",), {"layout": "stack", "angles_deg": [0, 90, 180]}),
        ["angles_deg", "at least 3 distinct"],
    ),
    "stack missing angles": (mutate(("polarizer",), {"layout": "stack"}), ["polarizer.angles_deg"]),
    "stack pattern": (
        mutate(("polarizer",), {"layout": "stack", "angles_deg": [0, 60, 120], "pattern_deg": [[0, 45], [90, 135]]}),
        ["'polarizer.pattern_deg'", "stack"],
    ),
    "bit depth low": (mutate(("bit_depth",), 7), ["bit_depth", "8..16"]),
    "bit depth high": (mutate(("bit_depth",), 17), ["bit_depth", "8..16"]),
    "bit depth string": (mutate(("bit_depth",), "8"), ["bit_depth", "integer"]),
    "black level full": (mutate(("black_level",), 255), ["black_level", "[0, 255)"]),
    "black level negative": (mutate(("black_level",), -1), ["black_level"]),
    "R not rotation": (mutate(("R_body_camera",), [[1, 0, 0], [0, 1, 0], [0, 0, -1]]), ["R_body_camera", "proper rotation"]),
    "R scaled": (mutate(("R_body_camera",), [[2, 0, 0], [0, -2, 0], [0, 0, -2]]), ["R_body_camera", "rotation"]),
    "R shape": (mutate(("R_body_camera",), [[1, 0], [0, 1]]), ["R_body_camera", "3x3"]),
    "sensor not object": (mutate(("sensor",), 3), ["sensor", "object"]),
    "full well": (mutate(("sensor",), {"full_well_e": 0}), ["sensor.full_well_e", "> 0"]),
    "read noise": (mutate(("sensor",), {"read_noise_e": -1}), ["sensor.read_noise_e"]),
    "extinction": (mutate(("sensor",), {"extinction_ratio": 1}), ["sensor.extinction_ratio", "> 1"]),
    "extinction string": (mutate(("sensor",), {"extinction_ratio": "300"}), ["sensor.extinction_ratio", "number"]),
    "fov zero": (mutate(("fov_deg",), 0), ["fov_deg", "(0, 360)"]),
    "fov string": (mutate(("fov_deg",), "185"), ["fov_deg", "number"]),
    "fov pinhole wide": (
        lambda d: mutate(("fov_deg",), 190)(mutate(("model",), "pinhole")(mutate(("D",), [])(d))),
        ["fov_deg", "180", "pinhole"],
    ),
}


def full() -> dict:
    d = minimal()
    d.update(bit_depth=8, black_level=0, R_body_camera=R_BODY_CAMERA_UP.tolist(), sensor={})
    return d


def test_the_valid_base_case_parses_to_its_typed_spec():
    spec = parse_camera(full())
    assert type(spec) is FisheyeSpec and spec.model == "fisheye"
    assert spec == FisheyeSpec(2448, 2048, np.array(minimal()["K"]), np.array(minimal()["D"]))
    assert spec == replace(default_fisheye_spec(), fov_deg=None)  # the preset is the example


def test_fov_limits_the_rays_of_the_lens():
    d = full()
    d["fov_deg"] = 185.0
    spec = parse_camera(d)
    assert spec.fov_deg == 185.0 and "fov_deg" not in camera_to_dict(parse_camera(full()))
    lens = spec.lens()
    assert np.rad2deg(lens.max_theta_rad) == pytest.approx(92.5)
    rays = lens.pixel_to_ray(np.array([[1223.5 + 840.0, 1023.5], [1223.5 + 700.0, 1023.5]]))
    assert np.isnan(rays[0]).all() and np.isfinite(rays[1]).all()


def assert_file_error(description: dict, path, words) -> str:
    """Writing ``description`` to ``path`` and loading it fails with a PolnavError that starts
    with the path and contains every one of ``words``; returns the message."""
    path.write_text(json.dumps(description))
    with pytest.raises(PolnavError) as e:
        read_camera_spec(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: ")
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    return msg


@pytest.mark.parametrize("name", list(CASES))
def test_each_error_names_the_file_and_the_problem(name, tmp_path):
    mutation, words = CASES[name]
    d = mutation(copy.deepcopy(full()))
    path = tmp_path / "my_camera.json"
    assert_file_error(d, path, words)
    with pytest.raises(PolnavError) as e:  # the same from a mapping
        parse_camera(d, source="cam-A")
    assert str(e.value).startswith("cam-A: ")


def test_pinhole_distortion_lengths():
    d = minimal()
    d.update(model="pinhole", K=[[1224.0, 0, 1223.5], [0, 1224.0, 1023.5], [0, 0, 1]])
    for D in ([], [-0.1, 0.01, 0, 0], [-0.1, 0.01, 0, 0, 0.001]):
        assert parse_camera({**d, "D": D}).D.tolist() == [float(x) for x in D]
    for D in ([-0.1], [-0.1, 0.01, 0], [0.0] * 8):
        with pytest.raises(PolnavError, match=r"D must be a list of 0 or 4 or 5 numbers for model 'pinhole'"):
            parse_camera({**d, "D": D})


def test_stack_layout_allows_odd_sizes_and_keeps_angles():
    d = minimal()
    d.update(width=641, height=479, K=[[800.0, 0, 320.0], [0, 800, 240], [0, 0, 1]])
    d["polarizer"] = {"layout": "stack", "angles_deg": [0, 45, 90, 135, 180]}
    spec = parse_camera(d)
    assert spec.polarizer == PolarizerSpec(layout="stack", pattern_deg=None, angles_deg=(0.0, 45.0, 90.0, 135.0, 180.0))


def test_numpy_arrays_in_a_mapping_are_accepted():
    d = minimal()
    d["K"] = np.array(d["K"])
    d["D"] = np.array(d["D"])
    assert parse_camera(d) == parse_camera(minimal())
    d["K"] = np.array([["a"] * 3] * 3)
    with pytest.raises(PolnavError, match="K must hold numbers"):
        parse_camera(d)


@pytest.mark.parametrize(
    "text, words",
    [
        ("{", ["invalid JSON", "line 1"]),
        ('{"model": "fisheye",}', ["invalid JSON"]),
        ("[1, 2]", ["camera description must be an object", "a list"]),
        ('"fisheye"', ["must be an object"]),
        ('{"model": "fisheye", "model": "pinhole"}', ["duplicate key 'model'"]),
        ('{"model": "fisheye", "width": 4, "height": 4, "K": [[1, 0, 1], [0, 1, 1], [0, 0, 1]], '
         '"D": [0, 0, 0, Infinity], "polarizer": {"layout": "dofp"}}', ["D must be finite"]),
    ],
)
def test_invalid_json(text, words, tmp_path):
    path = tmp_path / "cam.json"
    path.write_text(text)
    with pytest.raises(PolnavError) as e:
        read_camera_spec(path)
    assert str(e.value).startswith(f"{path}: ")
    for w in words:
        assert w in str(e.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(PolnavError, match=r"nope\.json: cannot read camera file"):
        read_camera_spec(tmp_path / "nope.json")
    with pytest.raises(PolnavError, match="cannot read camera file"):
        read_camera_spec(tmp_path)  # a directory
    binary = tmp_path / "cam.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(PolnavError, match=r"cam\.json: camera file is not UTF-8"):
        read_camera_spec(binary)


def test_an_invalid_spec_cannot_be_made_nor_written(tmp_path):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    with pytest.raises(PolnavError, match=r"D must be a list of 0 or 4 or 5 numbers for model 'pinhole', got 3"):
        PinholeSpec(640, 480, K, np.zeros(3))
    path = tmp_path / "cam.json"
    with pytest.raises(PolnavError, match=r"cam\.json: write_camera takes a Camera or a camera spec"):
        write_camera(camera_to_dict(PinholeSpec(640, 480, K, np.zeros(5))), path)
    assert not path.exists()
    write_camera(Camera(PinholeSpec(640, 480, K, np.zeros(5))), path)
    assert read_camera(path).spec == PinholeSpec(640, 480, K, np.zeros(5))


# -- fuzz: bad content is a PolnavError or a valid spec, never another exception ------------
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5000) | st.floats(-1e3, 1e3) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=5), children, max_size=3),
    max_leaves=12,
)
paths = st.sampled_from(
    [("model",), ("width",), ("height",), ("K",), ("K", 0), ("K", 1, 2), ("D",), ("D", 3), ("polarizer",),
     ("polarizer", "layout"), ("polarizer", "pattern_deg"), ("polarizer", "pattern_deg", 1), ("bit_depth",),
     ("black_level",), ("R_body_camera",), ("R_body_camera", 2), ("sensor",), ("sensor", "full_well_e"), ("extra",)]
)


@settings(max_examples=300, deadline=None)
@given(path=paths, value=json_values, delete=st.booleans())
def test_fuzzed_descriptions_raise_only_polnav_errors(path, value, delete):
    d = full()
    try:
        mutate(path, value, delete)(d)
    except (KeyError, IndexError, TypeError):
        return  # the mutation itself did not apply
    try:
        spec = parse_camera(d, source="fuzz")
    except PolnavError as e:
        assert str(e).startswith("fuzz: ")
    else:
        assert parse_camera(camera_to_dict(spec)) == spec


# -- catadioptric cameras ------------------------------------------------------------------
def catadioptric() -> dict:
    return {
        "model": "catadioptric",
        "width": 1392,
        "height": 1040,
        "mirror": {"shape": "spherical", "R_m": 0.02},
        "index": [1.44, 5.23],
        "pixel_scale_m": 4.4e-5,
        "centre_px": [695.5, 519.5],
        "polarizer": {"layout": "stack", "angles_deg": [0, 45, 90]},
    }


MIRRORS = [
    {"shape": "spherical", "R_m": 0.02},
    {"shape": "spherical", "R_m": 0.025, "rim_m": 0.02},
    {"shape": "uniform", "R_m": 0.02, "tmax_deg": 45.0},
    {"shape": "parabolic", "R_m": 0.02, "h_m": 0.015},
    {"shape": "hyperbolic", "R_m": 0.02, "h_m": 0.012, "e": 1.3},
]


@pytest.mark.parametrize("mirror", MIRRORS, ids=[m["shape"] + str(len(m)) for m in MIRRORS])
def test_catadioptric_round_trip(mirror, tmp_path):
    d = catadioptric()
    d["mirror"] = mirror
    d.update(occlusion_radius_px=30.0, bit_depth=12, black_level=16,
             polarizer={"layout": "stack", "angles_deg": [0, 60, 120]},
             R_body_camera=euler_zyx_to_matrix(0.02, -0.01, 0.0).tolist())
    spec = parse_camera(d)
    assert type(spec) is CatadioptricSpec and spec.model == "catadioptric"
    assert spec.mirror == MirrorSpec(**mirror, index=1.44 + 5.23j)
    assert spec.centre_px == (695.5, 519.5) and spec.occlusion_radius_px == 30.0
    assert parse_camera(camera_to_dict(spec)) == spec
    json.dumps(camera_to_dict(spec))
    path = tmp_path / "cata.json"
    write_camera(spec, path)
    assert read_camera_spec(path) == spec
    cam = Camera(spec)
    assert cam.lens.occlusion_radius_px == 30.0 and cam.lens.centre_px == (695.5, 519.5)


def test_catadioptric_defaults_and_preset():
    spec = parse_camera(catadioptric())
    np.testing.assert_array_equal(spec.R_body_camera, np.eye(3))  # looking down
    assert spec.occlusion_radius_px is None and spec.bit_depth == 8
    assert "occlusion_radius_px" not in camera_to_dict(spec)
    for preset in (default_catadioptric_spec(), default_catadioptric_spec(1392, 1040, 12, (0, 60, 120)),
                   default_catadioptric_spec(256, 256)):
        assert parse_camera(camera_to_dict(preset)) == preset
    lens = default_catadioptric_spec().lens()
    assert 0.9 * 512 < lens.rim_radius_px < 511.5  # the mirror fills most of the 1024 x 1024 frame
    lens = default_catadioptric_spec(1392, 1040).lens()
    assert lens.rim_radius_px < 519.5
    with pytest.raises(PolnavError, match="width"):
        default_catadioptric_spec(8, 256)


CATA_CASES = {
    "K given": (mutate(("K",), [[1, 0, 1], [0, 1, 1], [0, 0, 1]]), ["key 'K' does not apply", "catadioptric"]),
    "D given": (mutate(("D",), []), ["key 'D'"]),
    "fov given": (mutate(("fov_deg",), 180.0), ["key 'fov_deg'"]),
    "missing mirror": (mutate(("mirror",), delete=True), ["missing required key 'mirror'", "catadioptric"]),
    "missing index": (mutate(("index",), delete=True), ["missing required key 'index'"]),
    "missing scale": (mutate(("pixel_scale_m",), delete=True), ["missing required key 'pixel_scale_m'"]),
    "missing centre": (mutate(("centre_px",), delete=True), ["missing required key 'centre_px'"]),
    "mirror not object": (mutate(("mirror",), "spherical"), ["mirror", "object"]),
    "mirror no shape": (mutate(("mirror",), {"R_m": 0.02}), ["mirror.shape"]),
    "mirror bad shape": (mutate(("mirror", "shape"), "conical"), ["mirror.shape", "conical", "hyperbolic"]),
    "mirror unknown key": (mutate(("mirror", "radius"), 0.02), ["'mirror.radius'", "spherical", "R_m"]),
    "mirror other shape's key": (mutate(("mirror", "h_m"), 0.01), ["'mirror.h_m'", "spherical"]),
    "parabola without h": (mutate(("mirror",), {"shape": "parabolic", "R_m": 0.02}), ["'mirror.h_m'", "parabolic"]),
    "hyperbola without e": (mutate(("mirror",), {"shape": "hyperbolic", "R_m": 0.02, "h_m": 0.01}), ["'mirror.e'"]),
    "uniform without tmax": (mutate(("mirror",), {"shape": "uniform", "R_m": 0.02}), ["'mirror.tmax_deg'"]),
    "hyperbolic constraint": (mutate(("mirror",), {"shape": "hyperbolic", "R_m": 0.02, "h_m": 0.012, "e": 2.0}),
                              ["mirror", "R^2 > h^2 (e^2 - 1)"]),
    "eccentricity": (mutate(("mirror",), {"shape": "hyperbolic", "R_m": 0.02, "h_m": 0.01, "e": 0.9}),
                     ["eccentricity", "> 1"]),
    "tmax 90": (mutate(("mirror",), {"shape": "uniform", "R_m": 0.02, "tmax_deg": 90}), ["tmax"]),
    "negative R": (mutate(("mirror", "R_m"), -0.02), ["R_m", "> 0"]),
    "R string": (mutate(("mirror", "R_m"), "0.02"), ["mirror.R_m", "number"]),
    "rim beyond sphere": (mutate(("mirror", "rim_m"), 0.03), ["rim_m", "sphere radius"]),
    "index one number": (mutate(("index",), 1.44), ["index", "[n, k]"]),
    "index three numbers": (mutate(("index",), [1.44, 5.23, 0]), ["index", "[n, k]"]),
    "index negative k": (mutate(("index",), [1.44, -5.23]), ["index", "k >= 0"]),
    "index zero n": (mutate(("index",), [0, 5.23]), ["index", "n > 0"]),
    "scale zero": (mutate(("pixel_scale_m",), 0), ["pixel_scale_m", "> 0"]),
    "scale string": (mutate(("pixel_scale_m",), "4e-5"), ["pixel_scale_m", "number"]),
    "centre outside": (mutate(("centre_px",), [2000, 519.5]), ["centre_px", "outside"]),
    "centre shape": (mutate(("centre_px",), [1, 2, 3]), ["centre_px", "[cx, cy]"]),
    "occlusion beyond rim": (mutate(("occlusion_radius_px",), 500.0), ["occlusion_radius_px", "rim"]),
    "occlusion negative": (mutate(("occlusion_radius_px",), -1.0), ["occlusion_radius_px"]),
    "odd dofp": (mutate(("polarizer",), {"layout": "dofp"}), ["height", "even"]),
    "unknown key": (mutate(("focal",), 1.0), ["unknown key 'focal'", "mirror"]),
}


@pytest.mark.parametrize("name", list(CATA_CASES))
def test_each_catadioptric_error_names_the_file_and_the_problem(name, tmp_path):
    mutation, words = CATA_CASES[name]
    d = mutation(copy.deepcopy(catadioptric()))
    if name == "odd dofp":
        d["height"] = 1041
    assert_file_error(d, tmp_path / "cata.json", words)


cata_paths = st.sampled_from(
    [("model",), ("mirror",), ("mirror", "shape"), ("mirror", "R_m"), ("mirror", "h_m"), ("mirror", "e"),
     ("mirror", "tmax_deg"), ("mirror", "rim_m"), ("index",), ("index", 0), ("index", 1), ("pixel_scale_m",),
     ("centre_px",), ("centre_px", 0), ("occlusion_radius_px",), ("K",), ("polarizer",), ("extra",)]
)


@settings(max_examples=200, deadline=None)
@given(path=cata_paths, value=json_values, delete=st.booleans())
def test_fuzzed_catadioptric_descriptions_raise_only_polnav_errors(path, value, delete):
    d = catadioptric()
    try:
        mutate(path, value, delete)(d)
    except (KeyError, IndexError, TypeError):
        return
    try:
        spec = parse_camera(d, source="fuzz")
    except PolnavError as e:
        assert str(e).startswith("fuzz: ")
    else:
        assert parse_camera(camera_to_dict(spec)) == spec
