"""Solar position (NREL SPA) and time conversion: agreement with pvlib and with the NREL
report, broadcasting, the accepted time forms, the NED sun vector, and clear errors."""

import datetime as dt

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polnav.errors import PolnavError
from polnav.sun import (
    SolarPosition,
    delta_t_espenak_meeus,
    solar_position,
)
from polnav.timeconv import to_iso_utc, to_posix_seconds

T1950 = float(np.datetime64("1950-01-01T00:00:00", "s").astype(np.int64))
T2100 = float(np.datetime64("2100-01-01T00:00:00", "s").astype(np.int64))


def _azimuth_difference(a, b):
    return np.abs((np.asarray(a) - b + 180.0) % 360.0 - 180.0)


@pytest.fixture(scope="module")
def random_cases():
    """20,000 random times 1950-2100 and places (poles included), ours and pvlib's SPA."""
    spa = pytest.importorskip("pvlib.spa")
    rng = np.random.default_rng(20240705)
    n = 20_000
    t = rng.uniform(T1950, T2100, n)
    lat = rng.uniform(-90.0, 90.0, n)
    lat[:50], lat[50:100] = 90.0, -90.0
    lon = rng.uniform(-180.0, 180.0, n)
    lon[100:110], lon[110:120] = 180.0, -180.0
    alt = rng.uniform(0.0, 4000.0, n)
    pressure = rng.uniform(600.0, 1050.0, n)
    temp = rng.uniform(-30.0, 40.0, n)
    delta_t = delta_t_espenak_meeus(t)  # the same Delta T for both
    ours = solar_position(t, lat, lon, alt, pressure, temp, delta_t_s=delta_t)
    ours_geometric = solar_position(t, lat, lon, alt, pressure, temp, delta_t_s=delta_t, refraction=False)
    ref = spa.solar_position(t, lat, lon, alt, pressure, temp, delta_t, 0.5667, numthreads=None)
    return ours, ours_geometric, ref


def test_matches_pvlib_spa_within_half_a_millidegree(random_cases):
    ours, ours_geometric, ref = random_cases
    apparent_zenith, zenith, azimuth = ref[0], ref[1], ref[4]
    assert np.abs(ours.zenith_deg - apparent_zenith).max() <= 5e-4
    assert np.abs(ours_geometric.zenith_deg - zenith).max() <= 5e-4
    # Azimuth is undefined with the sun at the zenith or the nadir.
    defined = np.sin(np.radians(zenith)) > 1e-6
    assert np.all(defined[:-10])  # (random data do not come that close)
    assert _azimuth_difference(ours.azimuth_deg, azimuth)[defined].max() <= 5e-4
    assert np.array_equal(ours.azimuth_deg, ours_geometric.azimuth_deg)


def test_matches_pvlib_spa_to_a_microdegree_on_the_sky(random_cases):
    """Tighter than the contract: the angle between our and pvlib's sun directions."""
    ours, _, ref = random_cases
    theirs = SolarPosition(zenith_deg=ref[0], azimuth_deg=ref[4], elevation_deg=90 - ref[0]).sun_ned
    cos_sep = np.clip(np.sum(ours.sun_ned * theirs, axis=-1), -1.0, 1.0)
    sep_deg = np.degrees(np.arctan2(np.linalg.norm(np.cross(ours.sun_ned, theirs), axis=-1), cos_sep))
    assert sep_deg.max() < 1e-6


def test_default_delta_t_is_the_espenak_meeus_model_as_pvlib_computes_it():
    spa = pytest.importorskip("pvlib.spa")
    rng = np.random.default_rng(3)
    t = rng.uniform(T1950, T2100, 2000).astype("int64").astype("datetime64[s]")
    months = t.astype("datetime64[M]").astype(np.int64)
    expected = spa.calculate_deltat(months // 12 + 1970, months % 12 + 1)
    assert np.allclose(delta_t_espenak_meeus(t), expected, rtol=0, atol=1e-9)
    explicit = solar_position(t, 10.0, 20.0, delta_t_s=delta_t_espenak_meeus(t))
    default = solar_position(t, 10.0, 20.0)
    assert np.array_equal(default.zenith_deg, explicit.zenith_deg)


def test_reproduces_the_nrel_report_example():
    """NREL/TP-560-34302, appendix A.5: 2003-10-17 12:30:30 local time (UTC-7), Golden CO."""
    pos = solar_position("2003-10-17T12:30:30-07:00", 39.742476, -105.1786, alt_m=1830.14,
                         pressure_hpa=820.0, temperature_c=11.0, delta_t_s=67.0)
    assert abs(float(pos.zenith_deg) - 50.11162) <= 1e-5
    assert abs(float(pos.azimuth_deg) - 194.34024) <= 1e-5


def test_noon_sun_in_northern_summer_is_high_in_the_south():
    """Frame check without any reference code: June solstice, local noon at 47 N 0 E."""
    pos = solar_position("2021-06-21T12:01:40Z", 47.0, 0.0)
    assert float(pos.azimuth_deg) == pytest.approx(180.0, abs=0.5)
    assert float(pos.zenith_deg) == pytest.approx(47.0 - 23.44, abs=0.1)
    north, east, down = pos.sun_ned
    assert north < 0 and down < 0 and abs(east) < 0.01


def test_times_broadcast_against_places_as_a_grid():
    times = 1.6e9 + 3600.0 * np.arange(4.0)[:, None]
    lat = np.array([-60.0, 0.0, 45.0])
    lon = np.array([-120.0, 10.0, 170.0])
    grid = solar_position(times, lat, lon, alt_m=100.0)
    assert grid.zenith_deg.shape == grid.azimuth_deg.shape == grid.elevation_deg.shape == (4, 3)
    assert solar_position(times, lat, lon).sun_ned.shape == (4, 3, 3)
    for i in range(4):
        for j in range(3):
            one = solar_position(float(times[i, 0]), lat[j], lon[j], alt_m=100.0)
            assert one.zenith_deg.shape == ()
            # (to rounding: BLAS sums a batch in another order than one column)
            assert np.isclose(grid.zenith_deg[i, j], one.zenith_deg, rtol=0, atol=1e-9)
            assert np.isclose(grid.azimuth_deg[i, j], one.azimuth_deg, rtol=0, atol=1e-9)


def test_every_argument_broadcasts():
    p = solar_position(1.6e9, 45.0, 7.0, alt_m=[0.0, 1000.0], pressure_hpa=[[900.0], [1000.0]],
                       temperature_c=[[0.0], [20.0]], delta_t_s=69.0)
    assert p.zenith_deg.shape == (2, 2)
    assert p.zenith_deg[0, 0] != p.zenith_deg[1, 0]  # pressure and temperature act
    assert p.zenith_deg[0, 0] != p.zenith_deg[0, 1]  # altitude acts (parallax)


def test_large_inputs_give_the_same_answer_as_small_ones():
    """The chunked, threaded path agrees with one-at-a-time calls."""
    rng = np.random.default_rng(5)
    n = 70_000
    t, lat, lon = rng.uniform(T1950, T2100, n), rng.uniform(-90, 90, n), rng.uniform(-180, 180, n)
    big = solar_position(t, lat, lon)
    for i in rng.integers(0, n, 20):
        one = solar_position(t[i], lat[i], lon[i])
        assert big.zenith_deg[i] == pytest.approx(float(one.zenith_deg), abs=1e-9)
        assert big.azimuth_deg[i] == pytest.approx(float(one.azimuth_deg), abs=1e-9)


def test_all_time_forms_give_identical_positions():
    forms = [
        "2012-07-05T12:00:00.5+01:00",
        "2012-07-05T11:00:00.5Z",
        dt.datetime(2012, 7, 5, 11, 0, 0, 500000, tzinfo=dt.UTC),
        dt.datetime(2012, 7, 5, 6, 0, 0, 500000, tzinfo=dt.timezone(dt.timedelta(hours=-5))),
        np.datetime64("2012-07-05T11:00:00.500", "ms"),
        np.datetime64("2012-07-05T11:00:00.500000000", "ns"),
        1341486000.5,
    ]
    zen = {float(solar_position(f, 66.0, 18.0).zenith_deg) for f in forms}
    assert len(zen) == 1
    (expected,) = zen
    batch = solar_position(forms, 66.0, 18.0).zenith_deg
    assert batch.shape == (len(forms),) and np.all(batch == batch[0])
    assert batch[0] == pytest.approx(expected, abs=1e-9)
    pair = solar_position([forms[-1]] * 2, 66.0, 18.0).zenith_deg
    for seq in ([forms[0], forms[1]], [forms[2], forms[3]], np.array([forms[4], forms[5]])):
        assert np.all(solar_position(seq, 66.0, 18.0).zenith_deg == pair)
    assert np.all(to_posix_seconds(forms) == 1341486000.5)


def test_datetime64_of_any_unit_is_utc_and_keeps_sub_microseconds():
    base = 1341486000
    assert to_posix_seconds(np.datetime64("2012-07-05T11", "h")) == base
    assert to_posix_seconds(np.datetime64("2012-07-05", "D")) == base - 11 * 3600
    ns = to_posix_seconds(np.array(["2012-07-05T11:00:00.000000250"], dtype="datetime64[ns]"))
    assert ns.shape == (1,) and ns[0] - base == pytest.approx(250e-9, abs=1e-7)
    iso = to_posix_seconds("2012-07-05T11:00:00.000000250Z")
    assert iso - base == pytest.approx(250e-9, abs=1e-7) and iso == ns[0]


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=-6e10, max_value=2.5e11, allow_nan=False))
def test_iso_utc_strings_read_back_to_the_same_seconds(seconds):
    text = to_iso_utc(seconds)
    assert text.endswith("Z")
    assert to_posix_seconds(text) == pytest.approx(seconds, abs=5e-10, rel=0)


@settings(max_examples=100, deadline=None)
@given(st.integers(min_value=-2_000_000_000, max_value=6_000_000_000), st.integers(0, 999_999),
       st.integers(-14 * 60, 14 * 60))
def test_aware_datetimes_iso_strings_and_datetime64_agree(whole, micros, offset_min):
    zone = dt.timezone(dt.timedelta(minutes=offset_min))
    when = dt.datetime(1970, 1, 1, tzinfo=dt.UTC) + dt.timedelta(seconds=whole, microseconds=micros)
    local = when.astimezone(zone)
    as_datetime64 = np.datetime64(whole, "s") + np.timedelta64(micros, "us")
    values = to_posix_seconds([when, local, local.isoformat(), as_datetime64])
    assert np.all(values == values[0])
    assert values[0] == pytest.approx(whole + micros * 1e-6, abs=1e-6)


def test_sun_vector_is_unit_and_follows_the_ned_convention():
    rng = np.random.default_rng(11)
    n = 5000
    ours = solar_position(rng.uniform(T1950, T2100, n), rng.uniform(-90, 90, n), rng.uniform(-180, 180, n))
    v = ours.sun_ned
    z, a = np.radians(ours.zenith_deg), np.radians(ours.azimuth_deg)
    assert np.allclose(np.linalg.norm(v, axis=-1), 1.0, atol=1e-12)
    expected = np.stack([np.sin(z) * np.cos(a), np.sin(z) * np.sin(a), -np.cos(z)], axis=-1)
    assert np.allclose(v, expected, atol=1e-12)
    assert np.all(ours.elevation_deg == 90.0 - ours.zenith_deg)
    assert np.all((ours.azimuth_deg >= 0.0) & (ours.azimuth_deg < 360.0))
    assert np.all((ours.zenith_deg >= 0.0) & (ours.zenith_deg <= 180.0))


def test_refraction_lifts_the_sun_only_above_spa_limit():
    t = 1.6e9 + np.linspace(0, 86400, 2000)
    app = solar_position(t, 30.0, 0.0)
    geo = solar_position(t, 30.0, 0.0, refraction=False)
    lift = geo.zenith_deg - app.zenith_deg
    low = geo.elevation_deg < -(0.26667 + 0.5667)
    assert np.all(lift[low] == 0.0)
    assert np.all(lift[geo.elevation_deg > 0] > 0.0)
    assert lift.max() < 0.75


def test_longitudes_plus_and_minus_180_are_the_same_meridian():
    a = solar_position(1.6e9, 20.0, 180.0)
    b = solar_position(1.6e9, 20.0, -180.0)
    assert float(a.zenith_deg) == pytest.approx(float(b.zenith_deg), abs=1e-9)
    assert _azimuth_difference(a.azimuth_deg, b.azimuth_deg) < 1e-9


@pytest.mark.parametrize("kwargs, words", [
    (dict(time=dt.datetime(2012, 7, 5, 11, 0)), ["naive", "+00:00", "datetime64"]),
    (dict(time="2012-07-05T11:00:00"), ["no zone", "Z", "datetime64"]),
    (dict(time="2012-07-05"), ["no zone"]),
    (dict(time="not a time"), ["cannot parse", "not a time"]),
    (dict(time=float("nan")), ["finite", "nan"]),
    (dict(time=np.datetime64("NaT")), ["NaT"]),
    (dict(time=np.array(["2012-07-05", "NaT"], dtype="datetime64[D]")), ["NaT"]),
    (dict(time=np.datetime64("7000-01-01")), ["-2000..6000"]),
    (dict(lat_deg=91.0), ["lat_deg", "91"]),
    (dict(lat_deg=[10.0, -90.5]), ["lat_deg[1]", "-90.5"]),
    (dict(lat_deg=np.nan), ["lat_deg", "nan"]),
    (dict(lon_deg=200.0), ["lon_deg", "200", "-180"]),
    (dict(lon_deg=[0.0, np.inf]), ["lon_deg[1]", "inf"]),
    (dict(alt_m=np.nan), ["alt_m", "nan"]),
    (dict(pressure_hpa=101325.0), ["pressure_hpa", "101325", "Pa"]),
    (dict(pressure_hpa=-1.0), ["pressure_hpa", "-1"]),
    (dict(temperature_c=-300.0), ["temperature_c", "-300"]),
    (dict(temperature_c=np.nan), ["temperature_c", "nan"]),
    (dict(delta_t_s=np.nan), ["delta_t_s", "nan"]),
    (dict(lat_deg="north"), ["lat_deg", "north"]),
    (dict(refraction="yes"), ["refraction", "yes"]),
    (dict(lat_deg=[1.0, 2.0], lon_deg=[1.0, 2.0, 3.0]), ["broadcast", "lat_deg (2,)", "lon_deg (3,)"]),
])
def test_bad_inputs_are_clear_errors(kwargs, words):
    args = dict(time="2012-07-05T11:00:00Z", lat_deg=45.0, lon_deg=7.0) | kwargs
    with pytest.raises(PolnavError) as err:
        solar_position(**args)
    for w in words:
        assert w in str(err.value)


def test_delta_t_model_refuses_years_it_does_not_cover():
    with pytest.raises(PolnavError, match="delta_t_s"):
        solar_position(np.datetime64("4000-01-01"), 0.0, 0.0)
    assert np.isfinite(solar_position(np.datetime64("4000-01-01"), 0.0, 0.0, delta_t_s=0.0).zenith_deg)


def test_iso_utc_writes_whole_and_fractional_seconds():
    assert to_iso_utc(1341486000) == "2012-07-05T11:00:00Z"
    assert to_iso_utc(1341486000.25) == "2012-07-05T11:00:00.25Z"
    assert to_iso_utc(-0.5) == "1969-12-31T23:59:59.5Z"
    with pytest.raises(PolnavError):
        to_iso_utc(float("nan"))
    with pytest.raises(PolnavError):
        to_iso_utc([1.0, 2.0])
