"""The geomagnetic field (WMM2025 and IGRF-14 against their official test values, invariants,
refusals) and the tilt-compensated magnetometer heading (exact truth, invariances, its noise,
interpolation along a log)."""

import io
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.geomag import (
    POLE_MARGIN_DEG,
    _igrf_nt,
    declination_rad,
    mag_heading_along,
    mag_heading_rad,
    mag_heading_sigma_rad,
    magnetic_field_ned,
)
from polnav.geometry import euler_zyx_to_matrix, wrap_angle

#: NOAA NCEI's WMM2025 test values, as released with the model (file WMM2025_FINAL_TEST_VALUES.txt
#: of github.com/CIRES-Geomagnetism/wmm, the repository of the wmm-calculator package); the secular
#: variation columns are left out. Decimal year, height above WGS-84 (km), geodetic latitude and
#: longitude (deg), D, I (deg, to 0.01), H, X, Y, Z, F (nT, to 1).
WMM2025_TEST_VALUES = np.loadtxt(io.StringIO("""\
2025.0 28  89 -121  -99.77  88.47  1504   -255  -1482  56194 56214
2025.0 48  80  -96  -29.91  87.77  2164   1876  -1079  55623 55665
2025.0 54  82   87   54.89  87.68  2302   1324   1883  56741 56787
2025.0 65  43   93    0.50  64.10 24301  24300    211  50038 55627
2025.0 51 -33  109   -5.49 -67.50 21838  21738  -2090 -52710 57055
2025.0 39 -59   -8  -15.75 -58.55 14918  14358  -4049 -24389 28590
2025.0  3 -50 -103   27.96 -54.89 22106  19527  10363 -31438 38432
2025.0 94 -29 -110   15.74 -38.25 24182  23275   6559 -19064 30793
2025.0 66  14  143   -0.19  12.82 35004  35003   -117   7966 35899
2025.0 18   0   21    1.29 -26.06 29282  29275    660 -14317 32595
2025.5  6 -36 -137   20.28 -52.11 25353  23782   8787 -32578 41281
2025.5 63  26   81    0.51  41.07 34804  34803    308  30332 46167
2025.5 69  38 -144   12.93  56.97 23096  22511   5168  35526 42374
2025.5 50 -70 -133   57.21 -71.94 16657   9022  14002 -51085 53732
2025.5  8 -52  -75   14.91 -49.63 20006  19332   5148 -23533 30887
2025.5  8 -66   17  -33.14 -59.55 18155  15201  -9926 -30881 35822
2025.5 22 -37  140    9.28 -68.62 21689  21405   3499 -55398 59492
2025.5 40 -12 -129   10.76 -15.46 29106  28594   5432  -8053 30199
2025.5 44  33 -118   11.10  57.89 23679  23236   4558  37728 44543
2025.5 50 -81  -67   28.13 -67.61 18293  16133   8623 -44412 48032
2026.0 74 -57    3  -22.51 -58.65 14362  13268  -5498 -23576 27606
2026.0 46 -24 -122   14.01 -34.17 26639  25846   6449 -18080 32195
2026.0 69  23   63    1.17  35.92 34566  34559    708  25043 42685
2026.0 33  -3 -147    9.71  -2.12 30958  30514   5222  -1147 30979
2026.0 47 -72  -22   -6.32 -61.16 18393  18281  -2024 -33397 38127
2026.0 62 -14   99   -1.43 -44.70 33448  33438   -836 -33101 47058
2026.0 83  86  -46  -30.61  86.84  3000   2582  -1528  54279 54362
2026.0 82 -64   87  -81.74 -75.40 13974   2007 -13829 -53664 55453
2026.0 34 -19   43  -14.98 -52.33 20212  19526  -5224 -26183 33077
2026.0 56 -81   40  -59.77 -68.45 17878   9001 -15447 -45268 48670
2026.5 14   0   80   -3.10 -17.15 39489  39431  -2133 -12189 41327
2026.5 12 -82  -68   29.79 -68.07 18497  16053   9190 -45940 49524
2026.5 44 -46  -42  -11.36 -54.39 14140  13863  -2786 -19744 24286
2026.5 43  17   52    1.19  23.95 36003  35995    748  15991 39394
2026.5 64  10   78   -1.53   7.53 39442  39428  -1050   5215 39785
2026.5 12  33 -145   11.96  52.51 24672  24137   5112  32163 40536
2026.5 12 -79  115 -137.58 -77.37 13023  -9614  -8786 -58104 59546
2026.5 14 -33 -114   18.12 -44.10 24613  23393   7653 -23854 34276
2026.5 19  29   66    2.24  46.04 32750  32725   1278  33958 47178
2026.5 86 -11  167   10.24 -31.60 33105  32578   5883 -20368 38869
2027.0 37 -66   -5  -17.22 -59.04 17160  16391  -5080 -28608 33360
2027.0 67  72 -115   13.73  84.84  5027   4883   1193  55690 55916
2027.0 44  22  174    6.46  31.89 28867  28684   3250  17961 33999
2027.0 54  54  178    0.63  65.46 20617  20616    225  45150 49634
2027.0 57 -43   50  -48.27 -63.13 16833  11204 -12563 -33221 37243
2027.0 44 -43 -111   24.31 -52.57 22462  20472   9246 -29348 36957
2027.0 12 -63  178   57.87 -79.14 11721   6234   9925 -61076 62190
2027.0 38  27 -169    8.48  42.66 26107  25821   3852  24058 35502
2027.0 61  59  -77  -16.48  78.68 10885  10438  -3087  54398 55476
2027.0 67 -47  -32  -13.52 -57.98 12806  12451  -2994 -20475 24150
2027.5  8  62   53   19.39  76.67 12998  12260   4315  54850 56369
2027.5 77 -68   -7  -16.19 -59.82 17263  16578  -4814 -29680 34336
2027.5 98  -5  159    7.79 -23.22 33857  33545   4590 -14526 36842
2027.5 34 -29 -107   15.64 -37.45 24446  23540   6592 -18723 30792
2027.5 60  27   65    1.85  42.83 33079  33062   1069  30667 45108
2027.5 73 -72   95 -102.64 -76.49 13307  -2912 -12984 -55399 56975
2027.5 96 -46  -85   17.93 -47.37 19914  18948   6130 -21631 29402
2027.5  0 -13  -59  -17.49 -15.26 22401  21366  -6733  -6112 23220
2027.5 16  66 -178    0.37  75.67 13822  13821     89  54093 55831
2027.5 72 -87   38  -65.44 -70.97 16662   6926 -15154 -48296 51089
2028.0 49  20  167    5.10  26.82 30251  30131   2690  15296 33898
2028.0 71   5  -13   -6.47 -17.66 28323  28143  -3193  -9018 29724
2028.0 95  14   65   -0.51  17.44 36934  36932   -330  11601 38713
2028.0 86 -85  -79   41.09 -70.25 16867  12713  11085 -46988 49924
2028.0 30 -36  -64   -4.65 -40.08 17399  17341  -1411 -14640 22739
2028.0 75  79  125  -18.59  87.42  2582   2448   -823  57309 57367
2028.0 21   6  -32  -14.34  -8.70 28453  27567  -7045  -4352 28784
2028.0  1 -76  -75   29.87 -65.23 19598  16994   9761 -42480 46783
2028.0 45 -46  -41  -11.68 -54.96 13898  13610  -2813 -19816 24204
2028.0 11 -22  -21  -23.24 -57.67 13528  12431  -5338 -21374 25295
2028.5 28  54 -120   15.43  73.74 15286  14735   4067  52394 54578
2028.5 68 -58  156   41.57 -81.52  9283   6945   6160 -62264 62953
2028.5 39 -65  -88   29.45 -60.20 20609  17947  10132 -35983 41467
2028.5 27 -23   81  -13.27 -58.58 25625  24941  -5884 -41949 49156
2028.5 11  34    0    1.57  46.77 29089  29078    798  30946 42471
2028.5 72 -62   65  -67.87 -68.50 17435   6568 -16150 -44267 47577
2028.5 55  86   70   67.64  87.57  2370    902   2192  55926 55976
2028.5 59  32  163    0.15  43.10 28217  28217     75  26406 38646
2028.5 65  48  148   -9.55  61.79 23694  23365  -3931  44178 50130
2028.5 95  30   28    4.56  44.27 29786  29692   2368  29040 41600
2029.0 95 -60  -59    8.58 -55.17 18096  17893   2700 -26012 31687
2029.0 95 -70   42  -55.06 -64.54 18203  10426 -14921 -38237 42349
2029.0 50  87 -154  -73.48  89.07   907    258   -869  55992 56000
2029.0 58  32   19    4.11  46.03 29435  29359   2108  30508 42393
2029.0 57  34  -13   -1.89  45.74 28257  28242   -933  28997 40489
2029.0 38 -76   49  -64.28 -67.36 18413   7991 -16588 -44151 47837
2029.0 49 -50 -179   32.11 -71.33 18081  15315   9610 -53523 56494
2029.0 90 -55 -171   38.65 -72.79 16417  12822  10252 -52995 55480
2029.0 41  42  -19   -4.13  56.44 24503  24440  -1763  36930 44320
2029.0 19  46  -22   -5.65  60.89 22632  22522  -2227  40652 46527
2029.5 31  13 -132    9.04  31.41 28145  27796   4421  17188 32978
2029.5 93  -2  158    7.09 -17.84 34067  33807   4207 -10965 35788
2029.5 51 -76   40  -56.34 -66.22 18517  10264 -15413 -42019 45918
2029.5 64  22 -132   10.23  43.76 26015  25601   4620  24914 36021
2029.5 26 -65   55  -63.48 -65.71 18696   8347 -16729 -41432 45454
2029.5 66 -21   32  -14.63 -56.68 16100  15578  -4066 -24495 29312
2029.5 18   9 -172    9.24  15.85 30923  30521   4967   8779 32145
2029.5 63  88   26   36.52  87.37  2540   2041   1512  55287 55345
2029.5 33  17    5    0.89  13.77 34026  34022    531   8341 35034
2029.5 77 -18  138    4.45 -47.55 31848  31751   2472 -34817 47186
"""))

#: IGRF-14 test values from geomaglib's tests (tests/IGRF14_TEST_VALUES.txt of
#: github.com/CIRES-Geomagnetism/geomaglib): decimal year, height above WGS-84 (km), geodetic
#: latitude, longitude (deg), D, I (deg, to 0.001), H, F, X, Y, Z (nT, to 0.1).
IGRF14_TEST_VALUES = np.loadtxt(io.StringIO("""\
1900.0 0  80    0  -25.417  81.576   7989.0  54530.0   7215.7  -3428.9  53941.6
1980.0 0  80    0  -13.938  82.533   7093.1  54584.7   6884.2  -1708.6  54121.8
2020.0 0  80    0   -1.315  83.130   6579.8  55003.9   6578.0   -151.0  54609.0
2025.0 0  80    0    1.243  83.204   6528.9  55170.2   6527.4    141.6  54782.5
1900.0 1   0  -90    7.946  12.291  33731.5  34522.9  33407.7   4663.0   7349.4
1980.0 1   0  -90    6.902  19.109  30457.6  32233.8  30236.8   3660.2  10552.4
2020.0 1   0  -90    2.999  19.692  27970.4  29707.9  27932.1   1463.3  10010.7
2025.0 1   0  -90    2.390  19.646  27621.8  29329.1  27597.7   1151.6   9860.7
1900.0 2 -70   90  -68.619 -78.506  12356.9  62010.6   4504.9 -11506.4 -60766.9
1980.0 2 -70   90  -86.917 -75.515  14738.9  58927.1    792.6 -14717.6 -57054.1
2020.0 2 -70   90  -93.059 -75.230  14799.0  58047.5   -789.7 -14777.9 -56129.4
2025.0 2 -70   90  -94.165 -75.293  14743.4  58071.5  -1070.8 -14704.5 -56168.7
1900.0 5  45  135   -7.077  59.980  26140.0  52248.1  25940.9  -3220.5  45238.9
1980.0 5  45  135  -10.053  59.885  26236.5  52290.8  25833.7  -4579.6  45232.5
2020.0 5  45  135  -11.035  61.033  25618.8  52897.8  25145.1  -4903.7  46280.2
2025.0 5  45  135  -11.252  61.081  25640.2  53021.9  25147.3  -5003.2  46410.1
"""))

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "logs"

#: Canberra (a sample log's field), Zurich, and a high northern latitude; 2017, 2024, 2027
PLACES = [(-35.3626, 149.1653, 589.0, "2017-10-29T01:47:10Z"), (47.3977, 8.5456, 488.0, "2024-03-18T14:49:10Z"),
          (78.2, 15.6, 20.0, "2027-06-01T00:00:00Z")]


def _utc_of_year(year):
    """POSIX seconds of decimal years (the year plus the elapsed fraction of it)."""
    year = np.asarray(year, dtype=float)
    whole = np.floor(year).astype(np.int64)
    start, end = ((whole - 1970 + k).astype("datetime64[Y]").astype("datetime64[s]").astype(np.int64) for k in (0, 1))
    return start + (year - whole) * (end - start)


def _within_rounding(value, published, unit):
    """``value`` rounds to ``published`` given to ``unit`` (half a unit, and 1e-3 of it for values on a half)."""
    return np.abs(np.asarray(value) - published) <= 0.5 * unit * (1 + 2e-3)


def test_wmm2025_matches_the_official_test_values_to_their_published_precision():
    year, alt_km, lat, lon, dec, inc, h, x, y, z, f = WMM2025_TEST_VALUES.T
    b_nt = magnetic_field_ned(lat, lon, alt_km * 1000.0, _utc_of_year(year)) * 1000.0
    bh = np.hypot(b_nt[:, 0], b_nt[:, 1])
    for name, ours, published, unit in (
            ("X", b_nt[:, 0], x, 1.0), ("Y", b_nt[:, 1], y, 1.0), ("Z", b_nt[:, 2], z, 1.0), ("H", bh, h, 1.0),
            ("F", np.linalg.norm(b_nt, axis=1), f, 1.0), ("I", np.degrees(np.arctan2(b_nt[:, 2], bh)), inc, 0.01),
            ("D", np.degrees(declination_rad(lat, lon, alt_km * 1000.0, _utc_of_year(year))), dec, 0.01)):
        bad = ~_within_rounding(ours, published, unit)
        assert not bad.any(), f"{name}: rows {np.flatnonzero(bad)}: {ours[bad]} vs {published[bad]}"
    assert len(year) == 100


def test_igrf14_matches_its_test_values_to_their_published_precision():
    year, alt_km, lat, lon, dec, inc, h, f, x, y, z = IGRF14_TEST_VALUES.T
    b_nt = _igrf_nt(lat, lon, alt_km, year)
    before_wmm = year < 2024.8
    assert before_wmm.sum() == 12  # 1900, 1980, 2020 go through the public function; 2025 is WMM2025's
    public_nt = magnetic_field_ned(lat[before_wmm], lon[before_wmm], alt_km[before_wmm] * 1000.0,
                                   _utc_of_year(year[before_wmm])) * 1000.0
    assert np.allclose(public_nt, b_nt[before_wmm], rtol=0, atol=1e-6)
    bh = np.hypot(b_nt[:, 0], b_nt[:, 1])
    for name, ours, published, unit in (
            ("X", b_nt[:, 0], x, 0.1), ("Y", b_nt[:, 1], y, 0.1), ("Z", b_nt[:, 2], z, 0.1), ("H", bh, h, 0.1),
            ("F", np.linalg.norm(b_nt, axis=1), f, 0.1), ("I", np.degrees(np.arctan2(b_nt[:, 2], bh)), inc, 0.001),
            ("D", np.degrees(np.arctan2(b_nt[:, 1], b_nt[:, 0])), dec, 0.001)):
        bad = ~_within_rounding(ours, published, unit)
        assert not bad.any(), f"{name}: rows {np.flatnonzero(bad)}: {ours[bad]} vs {published[bad]}"


def test_igrf14_and_wmm2025_agree_within_the_wmm2025_error_model():
    """Where both are valid, IGRF-14 (what polnav uses before WMM2025) stays inside the WMM's
    1-sigma error (WMM2025 report: X 137, Y 89, Z 141 nT; D sqrt(0.26^2 + (5417/H)^2) deg)."""
    year, alt_km, lat, lon = WMM2025_TEST_VALUES.T[:4]
    wmm = magnetic_field_ned(lat, lon, alt_km * 1000.0, _utc_of_year(year)) * 1000.0
    igrf = _igrf_nt(lat, lon, alt_km, year)
    assert np.all(np.abs(wmm - igrf) < [137.0, 89.0, 141.0])
    bh = np.hypot(wmm[:, 0], wmm[:, 1])
    d_dec = np.degrees(wrap_angle(np.arctan2(wmm[:, 1], wmm[:, 0]) - np.arctan2(igrf[:, 1], igrf[:, 0])))
    assert np.all(np.abs(d_dec) < np.hypot(0.26, 5417.0 / bh))


def test_the_switch_to_wmm2025_on_its_release_day_is_a_step_inside_the_wmm_error():
    rng = np.random.default_rng(5)
    lat, lon = rng.uniform(-80, 80, 500), rng.uniform(-180, 180, 500)
    release = float(np.datetime64("2024-11-13T00:00:00", "s").astype(np.int64))
    before = magnetic_field_ned(lat, lon, 0.0, release - 1.0) * 1000.0
    after = magnetic_field_ned(lat, lon, 0.0, release) * 1000.0
    assert np.all(np.abs(after - before) < [137.0, 89.0, 141.0])
    assert np.abs(after - before).max() > 1.0  # the models differ: the switch is where it is said to be


def test_field_strength_is_between_20_and_70_microtesla_everywhere_at_flying_heights():
    rng = np.random.default_rng(11)
    n = 20000
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, n))) * (90.0 - POLE_MARGIN_DEG) / 90.0
    t = rng.uniform(_utc_of_year(1965.0), _utc_of_year(2029.999), n)
    f = np.linalg.norm(magnetic_field_ned(lat, rng.uniform(-180, 180, n), rng.uniform(-500, 20000, n), t), axis=-1)
    assert f.min() > 20.0 and f.max() < 70.0
    assert f.min() < 25.0 and f.max() > 60.0  # the South Atlantic anomaly and the southern dip pole were sampled


def test_declination_is_the_angle_of_the_horizontal_field_from_north():
    lat, lon, alt, utc = zip(*PLACES)
    b = magnetic_field_ned(lat, lon, alt, list(utc))
    assert np.array_equal(declination_rad(lat, lon, alt, list(utc)), np.arctan2(b[:, 1], b[:, 0]))
    # Canberra 2017 and Zurich 2024, east of north: 12.4 and 3.3 deg
    assert np.degrees(declination_rad(lat, lon, alt, list(utc)))[:2] == pytest.approx([12.43, 3.31], abs=0.01)


def test_inputs_broadcast_and_a_batch_across_both_models_equals_its_parts():
    t = _utc_of_year(np.array([2017.8, 2026.2, 1990.0]))
    lat = np.array([[-35.0], [47.0]])
    together = magnetic_field_ned(lat, [149.0, 8.5, -70.0], 100.0, t)
    assert together.shape == (2, 3, 3)
    for i in range(2):
        for j in range(3):
            assert np.array_equal(together[i, j], magnetic_field_ned(lat[i, 0], [149.0, 8.5, -70.0][j], 100.0, t[j]))
    assert magnetic_field_ned(10.0, 20.0, 0.0, t[0]).shape == (3,)
    assert declination_rad(10.0, 20.0, 0.0, t[0]).shape == ()
    assert magnetic_field_ned(np.zeros(0), 0.0, 0.0, t[0]).shape == (0, 3)


def test_longitude_wraps_and_every_time_form_is_one_time():
    t = "2021-05-01T12:00:00+02:00"
    posix = float(np.datetime64("2021-05-01T10:00:00", "s").astype(np.int64))
    ref = magnetic_field_ned(40.0, -170.0, 0.0, posix)
    for lon in (190.0, -530.0, 550.0):
        assert magnetic_field_ned(40.0, lon, 0.0, posix) == pytest.approx(ref, abs=1e-9)
    assert np.array_equal(magnetic_field_ned(40.0, -170.0, 0.0, t), ref)
    assert np.array_equal(magnetic_field_ned(40.0, -170.0, 0.0, np.datetime64("2021-05-01T10:00:00")), ref)


@pytest.mark.parametrize("pole", [1.0, -1.0])
def test_the_field_is_continuous_up_to_the_pole_margin(pole):
    lat = pole * (90.0 - np.array([0.1, 0.01, POLE_MARGIN_DEG]))
    b = magnetic_field_ned(lat, 30.0, 0.0, _utc_of_year(2026.0)) * 1000.0
    assert np.all(np.isfinite(b))
    assert np.abs(np.diff(b, axis=0)).max() < 100.0  # nT over the last 11 km; the 0.1-deg step is the largest
    assert np.sign(b[:, 2]).tolist() == [pole] * 3  # down in the north, up in the south


@pytest.mark.parametrize("args, words", [
    ((91.0, 0.0, 0.0, 1.7e9), "outside [-90, 90]"),
    ((-90.0, 0.0, 0.0, 1.7e9), "pole"),
    ((90.0 - POLE_MARGIN_DEG / 2, 0.0, 0.0, 1.7e9), "pole"),
    ((np.nan, 0.0, 0.0, 1.7e9), "lat_deg must be finite"),
    ((0.0, np.inf, 0.0, 1.7e9), "lon_deg must be finite"),
    ((0.0, 0.0, np.nan, 1.7e9), "alt_m must be finite"),
    ((0.0, 0.0, -2000.0, 1.7e9), "alt_m"),
    ((0.0, 0.0, 7e5, 1.7e9), "alt_m"),
    ((0.0, 0.0, 0.0, np.nan), "finite"),
    ((0.0, 0.0, 0.0, "2030-01-01T00:00:00Z"), "outside the geomagnetic models"),
    ((0.0, 0.0, 0.0, "1899-12-31T23:59:59Z"), "outside the geomagnetic models"),
    ((0.0, 0.0, 0.0, "2020-01-01T00:00:00"), "zone"),
    (([0.0, 1.0], [0.0, 1.0, 2.0], 0.0, 1.7e9), "broadcast"),
    (("north", 0.0, 0.0, 1.7e9), "lat_deg"),
])
def test_refuses_bad_inputs_with_a_clear_message(args, words):
    for fn in (magnetic_field_ned, declination_rad):
        with pytest.raises(PolnavError, match=re.escape(words)):
            fn(*args)


def _body_field(b_ned, roll, pitch, yaw):
    """``R_nb^T b_ned`` by scipy (intrinsic ZYX = Rz(yaw) Ry(pitch) Rx(roll)), independently of polnav."""
    r_nb = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=-1))
    return r_nb.inv().apply(b_ned)


def _random_attitudes(rng, n, max_pitch_deg=85.0):
    return (rng.uniform(-np.pi, np.pi, n), np.radians(rng.uniform(-max_pitch_deg, max_pitch_deg, n)),
            rng.uniform(-np.pi, np.pi, n))


@pytest.mark.parametrize("place", PLACES)
def test_mag_heading_recovers_the_true_yaw_exactly(place):
    rng = np.random.default_rng(3)
    roll, pitch, yaw = _random_attitudes(rng, 5000)
    b_ned = magnetic_field_ned(*place)
    dec = declination_rad(*place)
    body = _body_field(b_ned, roll, pitch, yaw)
    # the same through polnav's own matrix, as the convention's statement of R_nb
    assert np.allclose(body, np.einsum("nji,j->ni", euler_zyx_to_matrix(roll, pitch, yaw), b_ned), atol=1e-12)
    heading = mag_heading_rad(body, roll, pitch, dec)
    assert np.abs(wrap_angle(heading - yaw)).max() < 1e-9


def test_mag_heading_ignores_the_field_scale_and_units():
    rng = np.random.default_rng(4)
    roll, pitch, yaw = _random_attitudes(rng, 200)
    body = _body_field(magnetic_field_ned(*PLACES[0]), roll, pitch, yaw)
    ref = mag_heading_rad(body, roll, pitch, 0.2)
    for scale in (1e-3, 10.0, 1e4):  # mT, mGauss, nT...
        assert np.abs(wrap_angle(mag_heading_rad(body * scale, roll, pitch, 0.2) - ref)).max() < 1e-12


@settings(max_examples=300, deadline=None)
@given(roll=st.floats(-np.pi, np.pi), pitch=st.floats(-1.4, 1.4), yaw=st.floats(-np.pi, np.pi),
       inclination=st.floats(-1.45, 1.45), declination=st.floats(-np.pi, np.pi),
       strength=st.floats(1e-3, 1e3))
def test_mag_heading_recovers_any_yaw_away_from_pitch_90(roll, pitch, yaw, inclination, declination, strength):
    b_ned = strength * np.array([np.cos(inclination) * np.cos(declination), np.cos(inclination) * np.sin(declination),
                                 np.sin(inclination)])
    body = _body_field(b_ned, np.array([roll]), np.array([pitch]), np.array([yaw]))
    heading = mag_heading_rad(body, roll, pitch, declination)
    assert heading.shape == (1,)
    assert -np.pi < heading[0] <= np.pi
    # the error scales with the conditioning: 1/cos(inclination) (weak horizontal field)
    assert abs(wrap_angle(heading[0] - yaw)) < 1e-11 / np.cos(inclination)


def test_mag_heading_is_in_minus_pi_to_pi_closed_at_pi():
    # level, field pointing due south in body x: magnetic heading pi; with declination 0 stays pi
    assert mag_heading_rad([[-1.0, 0.0, 0.5]], 0.0, 0.0, 0.0)[0] == np.pi
    assert mag_heading_rad([[1.0, 0.0, 0.5]], 0.0, 0.0, np.pi)[0] == np.pi
    assert mag_heading_rad([[1.0, 0.0, 0.5]], 0.0, 0.0, -np.pi)[0] == np.pi
    assert mag_heading_rad([[1.0, 0.0, 0.5]], 0.0, 0.0, 3 * np.pi / 2)[0] == pytest.approx(-np.pi / 2)


def test_mag_heading_broadcasts_and_refuses_bad_shapes_and_values():
    body = np.tile([20.0, 5.0, 40.0], (4, 1))
    assert mag_heading_rad(body, 0.1, [0.0, 0.1, 0.2, 0.3], 0.05).shape == (4,)
    assert mag_heading_rad([20.0, 5.0, 40.0], 0.0, 0.0).shape == ()
    for args, words in (((body[:, :2], 0.0, 0.0), r"\(\.\.\., 3\)"), ((body, [0.0, 1.0], 0.0), "roll_rad"),
                        ((body, 0.0, np.zeros(5)), "pitch_rad"), ((body, 0.0, 0.0, np.zeros(3)), "declination_rad"),
                        ((np.full((4, 3), np.nan), 0.0, 0.0), "field_body_ut must be finite"),
                        ((body, np.inf, 0.0), "roll_rad must be finite")):
        with pytest.raises(PolnavError, match=words):
            mag_heading_rad(*args)


def test_heading_sigma_is_the_field_noise_over_the_horizontal_field():
    rng = np.random.default_rng(8)
    n = 40000
    b_ned = magnetic_field_ned(*PLACES[1])
    bh = float(np.hypot(b_ned[0], b_ned[1]))
    roll, pitch, yaw = _random_attitudes(rng, n, 60.0)
    sigma_ut = 0.3
    body = _body_field(b_ned, roll, pitch, yaw) + rng.normal(0.0, sigma_ut, (n, 3))
    err = wrap_angle(mag_heading_rad(body, roll, pitch, declination_rad(*PLACES[1])) - yaw)
    predicted = mag_heading_sigma_rad(sigma_ut, bh)
    assert predicted == pytest.approx(sigma_ut / bh)
    assert np.std(err) == pytest.approx(predicted, rel=0.03)  # 40000 samples: the std's own error is 0.4 %


def test_heading_sigma_is_infinite_without_a_horizontal_field_and_refuses_negatives():
    assert mag_heading_sigma_rad([0.1, 0.1], [0.0, 20.0]).tolist() == [np.inf, 0.1 / 20.0]
    with pytest.raises(PolnavError, match=">= 0"):
        mag_heading_sigma_rad(-0.1, 20.0)
    with pytest.raises(PolnavError, match="finite"):
        mag_heading_sigma_rad(0.1, np.nan)


def test_mag_heading_along_interpolates_the_attitude_and_drops_samples_outside_it():
    rng = np.random.default_rng(9)
    t_att = np.linspace(10.0, 20.0, 51)
    t_mag = np.sort(rng.uniform(8.0, 22.0, 300))
    roll_of_t = lambda t: 0.5 - 0.08 * t  # noqa: E731 (linear: interpolation is exact)
    pitch_of_t = lambda t: -0.3 + 0.05 * t  # noqa: E731
    yaw_of_t = lambda t: 2.0 * np.sin(t)  # noqa: E731 (any yaw: it is what the field gives)
    body = _body_field(magnetic_field_ned(*PLACES[0]), roll_of_t(t_mag), pitch_of_t(t_mag), yaw_of_t(t_mag))
    dec = declination_rad(*PLACES[0])
    t, heading = mag_heading_along(t_mag, body, t_att, roll_of_t(t_att), pitch_of_t(t_att), dec)
    inside = (t_mag >= 10.0) & (t_mag <= 20.0)
    assert np.array_equal(t, t_mag[inside]) and 0 < t.size < t_mag.size
    assert np.abs(wrap_angle(heading - yaw_of_t(t))).max() < 1e-9
    # a declination per sample is taken sample by sample
    _, shifted = mag_heading_along(t_mag, body, t_att, roll_of_t(t_att), pitch_of_t(t_att), dec + 0.01 * t_mag)
    assert np.abs(wrap_angle(shifted - heading - 0.01 * t)).max() < 1e-12


def test_mag_heading_along_interpolates_a_roll_through_180_degrees_the_short_way():
    t_att = np.array([0.0, 1.0])
    roll = np.array([np.pi - 0.1, -np.pi + 0.1])  # inverted, rolling through +-pi
    pitch = np.array([0.2, 0.2])
    t_mag = np.array([0.5])
    body = _body_field(magnetic_field_ned(*PLACES[1]), np.array([np.pi]), np.array([0.2]), np.array([1.0]))
    _, heading = mag_heading_along(t_mag, body, t_att, roll, pitch, declination_rad(*PLACES[1]))
    assert abs(wrap_angle(heading[0] - 1.0)) < 1e-9


@pytest.mark.parametrize("change, words", [
    ({"t_att_s": np.array([0.0, 2.0, 1.0])}, "strictly increasing"),
    ({"t_att_s": np.array([0.0])}, "M >= 2"),
    ({"roll_rad": np.zeros(2)}, "t_att_s, roll_rad and pitch_rad"),
    ({"field_body_ut": np.zeros((4, 3))}, "field_body_ut (N, 3)"),
    ({"t_mag_s": np.array([0.5, np.nan, 1.0])}, "t_mag_s must be finite"),
    ({"declination_rad": np.zeros(2)}, "declination_rad"),
])
def test_mag_heading_along_refuses_bad_inputs(change, words):
    args = {"t_mag_s": np.array([0.5, 1.0, 1.5]), "field_body_ut": np.tile([20.0, 1.0, 40.0], (3, 1)),
            "t_att_s": np.array([0.0, 1.0, 2.0]), "roll_rad": np.zeros(3), "pitch_rad": np.zeros(3),
            "declination_rad": 0.1}
    with pytest.raises(PolnavError, match=re.escape(words)):
        mag_heading_along(**{**args, **change})


needs_logs = pytest.mark.skipif(not LOGS.is_dir(), reason=f"real flight logs not present ({LOGS} is absent)")


@needs_logs
@pytest.mark.parametrize("name, median_abs_deg", [("test.BIN", 7.0), ("vtol.tlog", 2.0), ("sample_px4_events.ulg", 0.5)])
def test_on_the_sample_logs_the_magnetometer_heading_follows_the_autopilots_yaw(name, median_abs_deg):
    """The logs' own magnetometers, tilt-compensated with the logs' roll and pitch and the
    declination at the median GPS fix, against the autopilot's yaw (figures in docs and the
    replay's notes; bounds a little above what they are today)."""
    from polnav.io.logs import read_log

    log = read_log(LOGS / name)
    gps, att = log.gps, log.attitude
    fix = np.isfinite(gps.lat_deg) & (gps.fix_type >= 3)
    dec = declination_rad(np.median(gps.lat_deg[fix]), np.median(gps.lon_deg[fix]), np.median(gps.alt_m[fix]),
                          log.time_mapping.to_utc(np.median(att.t)))
    for mag in log.mag:
        t, heading = mag_heading_along(mag.t, mag.field_ut, att.t, att.roll, att.pitch, dec)
        diff = np.degrees(wrap_angle(heading - np.interp(t, att.t, np.unwrap(att.yaw))))
        assert t.size >= 0.9 * mag.t.size
        assert np.median(np.abs(diff)) < median_abs_deg, mag.name
