"""Polarizer layouts: DoFP mosaic geometry, channel order, interpolation; stacks; specs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polnav.camera.polarizer import (
    SONY_PATTERN_DEG,
    DofpLayout,
    PolarizerSpec,
    StackLayout,
    analyzer_intensity,
    analyzer_matrix,
    layout_from_spec,
)
from polnav.camera.stokes import aop_dop, stokes_from_aop_dop, stokes_from_intensities
from polnav.errors import PolnavError


def _angle_err(a, b):
    """|a - b| modulo pi."""
    d = np.mod(np.asarray(a) - np.asarray(b) + np.pi / 2, np.pi) - np.pi / 2
    return np.abs(d)


def _region_scene(h, w, block, rng):
    """Stokes map (h, w, 3) made of block x block regions, each with its own S0, AoP, DoP."""
    nr, nc = h // block, w // block
    s0 = rng.uniform(0.5, 2.0, (nr, nc))
    aop = rng.uniform(0.0, np.pi, (nr, nc))
    dop = rng.uniform(0.05, 1.0, (nr, nc))
    S = stokes_from_aop_dop(s0, aop, dop)
    return np.repeat(np.repeat(S, block, axis=0), block, axis=1), aop, dop


# -- analyzer -------------------------------------------------------------------------------
def test_ideal_analyzer_follows_the_convention_formula():
    S = np.array([2.0, 0.6, -0.8])
    phi = np.deg2rad(np.array([0.0, 30.0, 45.0, 90.0, 135.0, 170.0]))
    expected = (S[0] + S[1] * np.cos(2 * phi) + S[2] * np.sin(2 * phi)) / 2
    np.testing.assert_allclose(analyzer_intensity(S, phi), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(analyzer_matrix(phi) @ S, expected, rtol=0, atol=1e-15)


def test_finite_extinction_ratio_leaks_the_crossed_component():
    S = stokes_from_aop_dop(1.0, 0.0, 1.0)  # fully polarized along image +x
    er = 300.0
    assert analyzer_intensity(S, 0.0, er) == pytest.approx(1.0)  # k1 = 1 passes it all
    assert analyzer_intensity(S, np.pi / 2, er) == pytest.approx(1.0 / er)  # k2 leaks 1/ER
    assert analyzer_intensity(S, np.pi / 2) == pytest.approx(0.0, abs=1e-16)


def test_analyzer_rejects_bad_extinction_ratio_and_shape():
    with pytest.raises(PolnavError, match="extinction_ratio"):
        analyzer_intensity([1.0, 0.0, 0.0], 0.0, extinction_ratio=1.0)
    with pytest.raises(PolnavError, match=r"\(\.\.\., 3\)"):
        analyzer_intensity([1.0, 0.0], 0.0)


# -- DoFP layout ----------------------------------------------------------------------------
def test_sony_pattern_positions():
    layout = DofpLayout()
    deg = np.rad2deg(layout.angle_map(2, 2))
    assert deg[0, 0] == pytest.approx(90.0)  # row 0 col 0
    assert deg[0, 1] == pytest.approx(45.0)  # row 0 col 1
    assert deg[1, 0] == pytest.approx(135.0)  # row 1 col 0
    assert deg[1, 1] == pytest.approx(0.0)  # row 1 col 1
    np.testing.assert_allclose(np.rad2deg(layout.angle_map(4, 6)), np.tile(SONY_PATTERN_DEG, (2, 3)), atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(layout.angles_rad), [0.0, 45.0, 90.0, 135.0], atol=1e-12)


def test_sony_pattern_seen_through_light_polarized_along_image_x():
    """E along image +x (AoP 0) is brightest at row 1 col 1 (the 0 deg pixel), darkest at row 0
    col 0 (90 deg); AoP 90 deg the other way round."""
    layout = DofpLayout()
    for aop, bright, dark in [(0.0, (1, 1), (0, 0)), (np.pi / 2, (0, 0), (1, 1))]:
        raw = analyzer_intensity(stokes_from_aop_dop(1.0, aop, 1.0), layout.angle_map(2, 2))
        assert np.unravel_index(np.argmax(raw), raw.shape) == bright
        assert np.unravel_index(np.argmin(raw), raw.shape) == dark


def test_split_superpixels_channel_order_and_centres():
    layout = DofpLayout()
    h, w = 6, 8
    raw = np.rad2deg(layout.angle_map(h, w))  # each pixel holds its own angle in degrees
    sp = layout.split_superpixels(raw)
    assert sp.shape == (3, 4, 4)
    for k, ang in enumerate(layout.angles_rad):
        np.testing.assert_allclose(sp[..., k], np.rad2deg(ang))
    # superpixel (i, j) covers rows 2i..2i+1 and columns 2j..2j+1
    ids = np.arange(h * w).reshape(h, w)
    sp_ids = layout.split_superpixels(ids)
    for i in range(3):
        for j in range(4):
            assert set(sp_ids[i, j]) == set(ids[2 * i : 2 * i + 2, 2 * j : 2 * j + 2].ravel())
    u, v = layout.superpixel_centers(h, w)
    assert u.shape == v.shape == (3, 4)
    assert (u[1, 2], v[1, 2]) == (4.5, 2.5)


def test_split_keeps_integer_dtype():
    raw = np.arange(16, dtype=np.uint16).reshape(4, 4)
    assert DofpLayout().split_superpixels(raw).dtype == np.uint16


@pytest.mark.parametrize(
    "pattern",
    [SONY_PATTERN_DEG, ((0, 45), (135, 90)), ((45, 0), (90, 135)), ((0, 60), (120, 30)), ((10, 100), (55, 145))],
)
def test_mosaic_scene_recovers_the_aop_of_each_region(pattern):
    rng = np.random.default_rng(1)
    h, w, block = 16, 24, 4  # regions aligned to superpixels
    S, aop, dop = _region_scene(h, w, block, rng)
    layout = DofpLayout(pattern)
    raw = analyzer_intensity(S, layout.angle_map(h, w))
    S_hat = stokes_from_intensities(layout.split_superpixels(raw), layout.angles_rad)
    aop_hat, dop_hat = aop_dop(S_hat)
    half = block // 2
    np.testing.assert_array_less(_angle_err(aop_hat[::half, ::half], aop), 1e-12)
    np.testing.assert_allclose(dop_hat[::half, ::half], dop, rtol=0, atol=1e-12)
    # every superpixel of a region agrees
    np.testing.assert_array_less(_angle_err(aop_hat, np.repeat(np.repeat(aop, half, 0), half, 1)), 1e-12)


def test_generic_pattern_channel_order_is_ascending_modulo_180():
    layout = DofpLayout([[150, 20], [200, 95]])  # 200 deg is 20 deg: tie kept in raster order
    np.testing.assert_allclose(np.rad2deg(layout.angles_rad), [20.0, 20.0, 95.0, 150.0], atol=1e-12)
    np.testing.assert_array_equal(layout.cell_of_channel, [[0, 1], [1, 0], [1, 1], [0, 0]])
    np.testing.assert_array_equal(layout.channel_map, [[3, 0], [1, 2]])


def test_interpolate_keeps_own_channel_values_exactly():
    rng = np.random.default_rng(2)
    layout = DofpLayout()
    raw = rng.integers(0, 4096, (10, 14)).astype(np.uint16)
    dense = layout.interpolate(raw)
    assert dense.shape == (10, 14, 4) and dense.dtype == np.float64
    np.testing.assert_array_equal(layout.mosaic(dense), raw.astype(np.float64))
    idx = layout.channel_index_map(10, 14)
    np.testing.assert_array_equal(np.take_along_axis(dense, idx[..., None], -1)[..., 0], raw)


def test_interpolate_is_exact_on_linear_ramps_in_the_interior():
    layout = DofpLayout([[0, 60], [120, 30]])
    h, w = 12, 16
    v, u = np.mgrid[0:h, 0:w].astype(float)
    # a different ramp per channel, each sampled only at its own pixels
    coef = np.array([[3.0, 0.5, -1.25], [-2.0, 1.5, 0.75], [10.0, -0.25, 0.125], [0.0, 2.0, 2.0]])
    ramps = coef[:, 0] + coef[:, 1] * u[..., None] + coef[:, 2] * v[..., None]  # (h, w, 4)
    dense = layout.interpolate(layout.mosaic(ramps))
    np.testing.assert_allclose(dense[1:-1, 1:-1], ramps[1:-1, 1:-1], rtol=0, atol=1e-12)


def test_interpolate_borders_use_same_channel_samples_only():
    layout = DofpLayout()
    h, w = 8, 10
    # a constant value per channel: any blend with the zero fill or another channel would show
    const = np.array([11.0, 22.0, 33.0, 44.0])
    dense = layout.interpolate(layout.mosaic(np.broadcast_to(const, (h, w, 4))))
    np.testing.assert_array_equal(dense, np.broadcast_to(const, (h, w, 4)))


def _reference_bilinear(layout, raw):
    """Independent bilinear demosaic: numpy reflect padding (= OpenCV REFLECT_101) and explicit
    averaging of the same-channel neighbours."""
    h, w = raw.shape
    idx = layout.channel_index_map(h, w)
    out = np.empty((h, w, 4))
    for k in range(4):
        mask = (idx == k).astype(float)
        val = np.where(idx == k, raw, 0.0)
        pv = np.pad(val, 1, mode="reflect")
        pm = np.pad(mask, 1, mode="reflect")
        num = np.zeros((h, w))
        den = np.zeros((h, w))
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                wgt = (2 - abs(dr)) * (2 - abs(dc))
                num += wgt * pv[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
                den += wgt * pm[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        out[..., k] = num / den  # normalized by the weights of the samples actually present
    return out


@settings(max_examples=25, deadline=None)
@given(
    hh=st.integers(1, 6),
    ww=st.integers(1, 6),
    seed=st.integers(0, 2**31),
    pattern=st.sampled_from([SONY_PATTERN_DEG, ((0, 45), (135, 90)), ((0, 60), (120, 30))]),
)
def test_interpolate_matches_an_independent_bilinear_reference(hh, ww, seed, pattern):
    layout = DofpLayout(pattern)
    raw = np.random.default_rng(seed).uniform(0, 255, (2 * hh, 2 * ww))
    np.testing.assert_allclose(layout.interpolate(raw), _reference_bilinear(layout, raw), rtol=0, atol=1e-9)


def test_mosaic_picks_each_pixels_own_channel():
    layout = DofpLayout()
    h, w = 4, 6
    ch = np.broadcast_to(np.arange(4, dtype=np.uint8), (h, w, 4))
    raw = layout.mosaic(ch)
    assert raw.dtype == np.uint8
    np.testing.assert_array_equal(raw, layout.channel_index_map(h, w))
    np.testing.assert_array_equal(raw[:2, :2], [[2, 1], [3, 0]])  # 90, 45 / 135, 0 deg channels


@pytest.mark.parametrize("shape", [(3, 4), (4, 5), (4,), (2, 2, 2), (0, 4)])
def test_dofp_rejects_bad_raw_shapes(shape):
    layout = DofpLayout()
    with pytest.raises(PolnavError):
        layout.split_superpixels(np.zeros(shape))
    with pytest.raises(PolnavError):
        layout.interpolate(np.zeros(shape))


def test_dofp_rejects_bad_patterns_and_channels():
    with pytest.raises(PolnavError, match="2x2"):
        DofpLayout([0, 45, 90, 135])
    with pytest.raises(PolnavError, match="finite"):
        DofpLayout([[0, np.nan], [90, 135]])
    with pytest.raises(PolnavError, match=r"\(H, W, 4\)"):
        DofpLayout().mosaic(np.zeros((4, 4, 3)))
    with pytest.raises(PolnavError, match="even"):
        DofpLayout().mosaic(np.zeros((4, 3, 4)))


# -- stack layout ---------------------------------------------------------------------------
def test_stack_layout_stacks_in_the_given_order():
    layout = StackLayout([0, 60, 120])
    np.testing.assert_allclose(layout.angles_rad, np.deg2rad([0, 60, 120]))
    imgs = [np.full((3, 5), k, dtype=np.uint8) for k in range(3)]
    out = layout.stack(imgs)
    assert out.shape == (3, 5, 3) and out.dtype == np.uint8
    np.testing.assert_array_equal(out[1, 2], [0, 1, 2])
    np.testing.assert_array_equal(layout.stack(np.stack(imgs)), out)


def test_stack_layout_checks_shapes_and_angles():
    layout = StackLayout([0, 45, 90])
    with pytest.raises(PolnavError, match="expected 3 images"):
        layout.stack([np.zeros((2, 2))] * 2)
    with pytest.raises(PolnavError, match="one shape"):
        layout.stack([np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 2))])
    with pytest.raises(PolnavError, match="2-D"):
        layout.stack([np.zeros(4)] * 3)
    with pytest.raises(PolnavError, match=r"\(n, H, W\)"):
        layout.stack(np.zeros((3, 4)))
    with pytest.raises(PolnavError, match="3 distinct"):
        StackLayout([0, 90, 180])


def test_layout_from_spec():
    assert layout_from_spec(PolarizerSpec()) == DofpLayout()
    assert layout_from_spec(PolarizerSpec(pattern_deg=None)) == DofpLayout(SONY_PATTERN_DEG)
    assert layout_from_spec(PolarizerSpec("dofp", ((0, 45), (135, 90)))) == DofpLayout([[0, 45], [135, 90]])
    assert layout_from_spec(PolarizerSpec("stack", None, (0, 60, 120))) == StackLayout([0, 60, 120])
    with pytest.raises(PolnavError, match="angles_deg"):
        layout_from_spec(PolarizerSpec("stack", None, None))
    with pytest.raises(PolnavError, match="dofp"):
        layout_from_spec(PolarizerSpec("bayer"))
