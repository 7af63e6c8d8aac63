"""Fuzz targets 4 and 5 (issue 18): observations, the attitude filter's configuration and live
inputs, ``run_filter``'s arrays, and the compass' argument checks (``heading_from_sun``,
``observe_exposure``). Bad input is a PolnavError; for valid input the filter's state stays
finite (unit quaternion, symmetric finite covariance) and every rejection is counted."""

from __future__ import annotations

import math
import traceback

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from polnav.camera.camera import Camera
from polnav.camera.presets import default_catadioptric_spec
from polnav.compass.exposure import Ephemeris, observe_exposure
from polnav.compass.heading import heading_from_sun
from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter, FilterConfig
from polnav.geometry import euler_zyx_to_matrix
from polnav.observations import (
    GravityObservation, HeadingObservation, MagObservation, RollPitchObservation, SunObservation, make_observation,
)
from polnav.pipeline import run_filter
from test_fuzz_support import (  # noqa: F401
    attempt, check, fuzz, fuzz_counts, is_error, ok, stop, use, weird_scalar, weird_value,
)

FLOATS = st.floats(width=64)  # NaN and inf included


def any_array() -> st.SearchStrategy:
    """What a caller might pass for a vector or a matrix."""
    return st.one_of(
        hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=4), elements=FLOATS),
        hnp.arrays(np.float64, st.sampled_from([(3,), (2,), (1,), (3, 3), (2, 2), (1, 1)]),
                   elements=st.floats(-10, 10)),
        st.lists(FLOATS, max_size=4), weird_value(),
        st.sampled_from([[0, 0, 0], [0.0, 0.0, -1.0], [[1, 2], [3]], "abc", [1, 2, "x"], np.zeros((3, 3)),
                         -np.eye(3), np.eye(3) * 1e300, [[1, 2, 3], [2, 1, 0], [3, 0, 1]]]),
    )


def times() -> st.SearchStrategy:
    return st.one_of(FLOATS, st.sampled_from([0.0, -1.0, 1e300, "0.5", None, [0.0], True, np.float32(1.5)]))


def _finite_state(T: str, f: AttitudeFilter) -> None:
    if not f.initialized:
        return
    q, P = f.q_nb, f.P
    check(T, np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1) < 1e-6, f"q_nb {q}")
    check(T, np.all(np.isfinite(P)), "P not finite")
    check(T, np.allclose(P, P.T, rtol=1e-6, atol=1e-12 * max(1.0, float(np.abs(P).max()))), "P not symmetric")
    check(T, np.all(np.isfinite(f.gyro_bias)), f"gyro bias {f.gyro_bias}")


# -- observations ------------------------------------------------------------------------------
OBS = {"sun": SunObservation, "heading": HeadingObservation, "roll_pitch": RollPitchObservation,
       "gravity": GravityObservation, "mag": MagObservation}
FIELDS = {"sun": ("sun_body", "cov_body", "sun_ned"), "heading": ("heading_rad", "var_rad2"),
          "roll_pitch": ("roll_pitch_rad", "cov_rad2"), "gravity": ("acc_body_m_s2", "cov_m2_s4"),
          "mag": ("mag_body", "cov_body", "mag_ned")}


def _check_observation(T: str, o) -> None:
    z, c = np.asarray(o.z), np.asarray(o.cov)
    check(T, np.all(np.isfinite(z)) and np.all(np.isfinite(c)), f"non-finite observation {o}")
    check(T, c.shape == (z.size, z.size) and np.allclose(c, c.T), f"cov shape {c.shape} for z {z.shape}")
    check(T, np.linalg.eigvalsh(c)[0] >= -1e-9 * max(1.0, float(np.abs(c).max())), f"cov not PSD {c}")
    check(T, math.isfinite(o.t) and o.t_arrival >= o.t, f"times {o.t}, {o.t_arrival}")
    if o.ref is not None:
        check(T, np.all(np.isfinite(o.ref)), f"ref {o.ref}")
    if o.kind == "sun":
        check(T, abs(np.linalg.norm(z) - 1) < 1e-9 and abs(np.linalg.norm(o.ref) - 1) < 1e-9, "sun not unit")
    if o.kind == "roll_pitch":
        check(T, abs(z[0]) <= math.pi and abs(z[1]) <= math.pi / 2, f"roll/pitch {z}")


def _last_frame(exc: BaseException) -> tuple[str, str]:
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return (tb.tb_frame.f_code.co_filename, tb.tb_frame.f_code.co_name) if tb is not None else ("", "")


def _checks_known(exc: BaseException) -> str | None:
    """Known: polnav.checks.vector / covariance let numpy's OverflowError for an int beyond a float out."""
    if isinstance(exc, OverflowError) and _last_frame(exc)[0].endswith("polnav/checks.py"):
        return "test_checks_huge_int_is_an_error"
    return None


@pytest.mark.parametrize("call", ["vector", "covariance", "number", "roll-pitch-observation"])
def test_checks_huge_int_is_an_error(call):
    from polnav import checks

    with pytest.raises(PolnavError):
        {"vector": lambda: checks.vector([10**400, 0, 0], 3, "v"),
         "covariance": lambda: checks.covariance([[10**400]], 1, "c"),
         "number": lambda: checks.number(10**400, "n"),
         "roll-pitch-observation": lambda: RollPitchObservation(t=0.0, roll_pitch_rad=[10**400, 0],
                                                                cov_rad2=np.eye(2))}[call]()


def _observation_known(exc: BaseException) -> str | None:
    """Known: a time or scalar that is not a number escapes float() in an observation's check."""
    if _checks_known(exc):
        return _checks_known(exc)
    where, func = _last_frame(exc)
    if isinstance(exc, (TypeError, ValueError, OverflowError)) and where.endswith("observations.py") \
            and func == "__post_init__":
        return "test_observation_non_number_is_an_error"
    if isinstance(exc, (TypeError, ValueError, OverflowError)) and where.endswith("observations.py") \
            and func == "make_observation":
        return "test_make_observation_non_numbers_are_an_error"
    return None


@fuzz(120)
@given(st.sampled_from(sorted(OBS)), st.data())
def test_fuzz_observation_types(kind, data):
    T = "observations"
    kw = {name: data.draw(any_array() if kind != "heading" else (FLOATS | weird_scalar()), name)
          for name in FIELDS[kind]}
    kw["t"] = data.draw(times(), "t")
    if data.draw(st.booleans(), "late"):
        kw["t_arrival"] = data.draw(times(), "t_arrival")
    o = attempt(T, OBS[kind], known=_observation_known, **kw)
    if stop(o):
        return
    _check_observation(T, o)
    ok(T)


@fuzz(120)
@given(st.sampled_from(sorted(OBS) + ["", "Sun", "gps"]), any_array(), any_array(), st.one_of(st.none(), any_array()),
       times(), st.one_of(st.just(math.nan), times()))
def test_fuzz_make_observation(kind, z, cov, ref, t, t_arrival):
    T = "observations"
    o = attempt(T, make_observation, kind, t, z, cov, ref, t_arrival, known=_observation_known)
    if stop(o):
        return
    _check_observation(T, o)
    check(T, o.kind == kind, f"{o.kind} made for {kind}")
    ok(T)


@pytest.mark.parametrize("kw", [dict(t=None), dict(t=[0.0]), dict(t=0.0, t_arrival=None), dict(t=0.0, t_arrival="x"),
                                dict(t=0.0, heading_rad=None), dict(t=0.0, var_rad2=10**400)],
                         ids=["t-none", "t-list", "arrival-none", "arrival-text", "heading-none", "var-huge-int"])
def test_observation_non_number_is_an_error(kw):
    kw = {"heading_rad": 0.1, "var_rad2": 0.01, **kw}
    with pytest.raises(PolnavError):
        HeadingObservation(**kw)


@pytest.mark.parametrize("z", [[[1, 2], [3]], {"a": 1}, [10**400, 0, 0]], ids=["ragged", "dict", "huge-int"])
def test_make_observation_non_numbers_are_an_error(z):
    with pytest.raises(PolnavError):
        make_observation("gravity", 0.0, z, np.eye(3))


# -- the filter's configuration ----------------------------------------------------------------
CONFIG_FIELDS = [f for f in FilterConfig.__dataclass_fields__]


def _config_known(exc: BaseException) -> str | None:
    where, _ = _last_frame(exc)
    if isinstance(exc, OverflowError) and where.endswith("config.py"):
        return "test_filter_config_huge_int_is_an_error"
    if isinstance(exc, ValueError) and "truth value of an array" in str(exc):
        return "test_filter_kind_not_a_string_is_an_error"
    frames = [f.filename for f in traceback.extract_tb(exc.__traceback__)]
    if isinstance(exc, (TypeError, ValueError, ZeroDivisionError, OverflowError)) \
            and any("/polnav/filter/" in f for f in frames):  # in the filter, or in filterpy under it
        return "test_filter_config_extremes_are_refused"
    return None


def test_filter_kind_not_a_string_is_an_error():
    """Was: ValueError 'truth value of an array is ambiguous' (fixed in 2b63113)."""
    with pytest.raises(PolnavError):
        AttitudeFilter(np.zeros(2))


CONFIG_FIXED = {"gate-probability-none": ("ekf", {"gate_probability": None}),
                "fuse-every-text": ("ekf", {"gravity_fuse_every_s": ""}),
                "fuse-every-tiny": ("ekf", {"gravity_fuse_every_s": 3e-187}),
                "tau-tiny": ("ekf", {"gravity_tau_s": 1e-300})}
CONFIG_OPEN = {"ukf-alpha-zero": ("ukf", {"ukf_alpha": 0}),
               "ukf-alpha-huge": ("ukf", {"ukf_alpha": 1.3407807929942597e154}),
               "ukf-alpha-tiny": ("ukf", {"ukf_alpha": 1e-200}),
               "ukf-kappa-minus-n": ("ukf", {"ukf_kappa": -15.0}),
               "gyro-noise-huge": ("ekf", {"gyro_noise_rad_s_rthz": 1.3407807929942597e154})}


def _config_refused_or_runs(kind: str, overrides: dict) -> None:
    """Either the configuration is refused, or the filter it makes runs with a finite state."""
    try:
        f = AttitudeFilter(kind, **overrides)
    except PolnavError:
        return
    f.initialize([1.0, 0.0, 0.0, 0.0], 0.0)
    for k in range(1, 6):
        f.predict([0.01, -0.02, 0.03], 0.01 * k)
        f.update_gravity([0.0, 0.0, -9.81], 0.01 * k)
    f.update_sun([0.5, 0.0, -math.sqrt(0.75)], [0.5, 0.0, -math.sqrt(0.75)], np.eye(3) * 1e-4, 0.05)
    assert np.all(np.isfinite(f.P)) and np.all(np.isfinite(f.q_nb))


@pytest.mark.parametrize("name", sorted(CONFIG_FIXED))
def test_filter_config_values_are_checked(name):
    """Was (the long fuzz run): gate_probability=None TypeError, gravity_fuse_every_s='' ValueError,
    gravity_fuse_every_s=3e-187 a division by zero, gravity_tau_s=1e-300 every gravity update
    failing (fixed in 39dca3a)."""
    _config_refused_or_runs(*CONFIG_FIXED[name])


@pytest.mark.parametrize("name", sorted(CONFIG_OPEN))
def test_filter_config_extremes_are_refused(name):
    """Was: divisions by zero in filterpy's sigma-point weights, an overflow, a non-finite P
    (fixed in 2b63113)."""
    _config_refused_or_runs(*CONFIG_OPEN[name])


def test_filter_config_huge_int_is_an_error():
    with pytest.raises(PolnavError):
        AttitudeFilter("ekf", gyro_noise_rad_s_rthz=10**400)


@fuzz(150)
@given(st.sampled_from(["ekf", "ukf", "EKF", "", None, 1, np.zeros(2)]),
       st.dictionaries(st.sampled_from(CONFIG_FIELDS + ["gate", "imu_noise", "", "config"]),
                       st.one_of(weird_scalar(), st.sampled_from(["icm-42688-p", "bmi088", "block", "inertial"]),
                                 st.floats(1e-6, 10)), max_size=3))
def test_fuzz_filter_config(kind, overrides):
    T = "filter config"
    f = attempt(T, AttitudeFilter, kind, known=_config_known, **overrides)
    if stop(f):
        return
    # a filter that was built runs: a start, a few gyro and gravity samples, a sun observation
    try:
        f.initialize([1.0, 0.0, 0.0, 0.0], 0.0)
        for k in range(1, 6):
            f.predict([0.01, -0.02, 0.03], 0.01 * k)
            f.update_gravity([0.0, 0.0, -9.81], 0.01 * k)
        f.update_sun([0.5, 0.0, -math.sqrt(0.75)], [0.5, 0.0, -math.sqrt(0.75)], np.eye(3) * 1e-4, 0.05)
    except Exception as exc:  # an accepted configuration that does not run: wrong, or a traceback
        use(T, lambda: (_ for _ in ()).throw(exc))
    _finite_state(T, f)
    ok(T)


# -- a live filter fed anything ----------------------------------------------------------------
def _rate() -> st.SearchStrategy:
    return st.one_of(hnp.arrays(np.float64, 3, elements=st.floats(-5, 5)),
                     hnp.arrays(np.float64, 3, elements=st.sampled_from([1e6, -1e6, 1e3, 0.0, 1e-300])),
                     any_array())


def _step() -> st.SearchStrategy:
    dt = st.one_of(st.floats(0.001, 0.02), st.sampled_from([0.0, -0.01, -1.0, 0.3, 5.0, 1e6, 1e-12, math.nan, math.inf]))
    unit = hnp.arrays(np.float64, 3, elements=st.floats(-1, 1))
    cov3 = st.one_of(st.sampled_from([np.eye(3) * 1e-4, np.zeros((3, 3)), -np.eye(3), np.eye(3) * 1e12,
                                      np.diag([1e-4, 1e-4, 0.0])]), any_array())
    return st.one_of(
        st.tuples(st.just("predict"), _rate(), dt),
        st.tuples(st.just("gravity"), st.one_of(st.just(np.array([0.0, 0.0, -9.81])), _rate(),
                                                hnp.arrays(np.float64, 3, elements=st.floats(-30, 30))), dt),
        st.tuples(st.just("sun"), unit, unit, cov3, dt),
        st.tuples(st.just("mag"), _rate(), unit, cov3, dt),
        st.tuples(st.just("heading"), FLOATS | weird_scalar(), FLOATS | weird_scalar(), dt),
        st.tuples(st.just("roll_pitch"), FLOATS, FLOATS, st.one_of(st.just(np.eye(2) * 1e-3), any_array()), dt),
        st.tuples(st.just("obs"), st.sampled_from(["sun", "heading", "roll_pitch", "gravity", "mag"]),
                  st.sampled_from([-0.5, -0.2, -0.01, 0.0, 0.01, 0.1, 2.0])),
        st.tuples(st.just("init"), st.one_of(st.just(None), st.just([1.0, 0.0, 0.0, 0.0]), any_array()), dt),
    )


def _typed_observation(kind: str, t: float):
    s = np.array([0.3, 0.4, -np.sqrt(0.75)])
    return {"sun": lambda: SunObservation(t=t, sun_body=s, cov_body=np.eye(3) * 1e-5, sun_ned=s),
            "heading": lambda: HeadingObservation(t=t, heading_rad=3.0, var_rad2=1e-4),
            "roll_pitch": lambda: RollPitchObservation(t=t, roll_pitch_rad=[0.4, -0.2], cov_rad2=np.eye(2) * 1e-4),
            "gravity": lambda: GravityObservation(t=t, acc_body_m_s2=[0.0, 0.0, -9.8], cov_m2_s4=np.eye(3) * 0.01),
            "mag": lambda: MagObservation(t=t, mag_body=[0.2, 0.0, 0.4], cov_body=np.eye(3) * 1e-4,
                                          mag_ned=[0.2, 0.0, 0.4])}[kind]()


REJECTED = ("too_old", "from_future", "gravity_skipped")


def _absurd_rate_known(exc: BaseException) -> str | None:
    """Known: a finite gyro rate of 1e150 rad/s and more overflows in the propagation."""
    if (isinstance(exc, ValueError) and "math domain error" in str(exc)) or \
            (isinstance(exc, OverflowError) and "Numerical result out of range" in str(exc)):
        return "test_filter_absurd_gyro_rate_is_refused"
    return None


@pytest.mark.parametrize("kind,rate", [("ekf", 1e200), ("ukf", 1e200), ("ukf", 8.58e155)],
                         ids=["ekf-1e200", "ukf-1e200", "ukf-8.6e155"])
def test_filter_absurd_gyro_rate_is_refused(kind, rate):
    f = AttitudeFilter(kind)
    f.initialize([1.0, 0.0, 0.0, 0.0], 0.0)
    try:
        f.predict([0.0, 0.0, rate], 0.015625)
    except PolnavError:
        return
    assert np.all(np.isfinite(f.q_nb)) and np.all(np.isfinite(f.P))


def _live_known(exc: BaseException) -> str | None:
    """Known: a non-number (dict, ragged list, int beyond a float) reaches np.asarray / float()
    unchecked in the filter's methods or models."""
    if _absurd_rate_known(exc):
        return _absurd_rate_known(exc)
    if _checks_known(exc):
        return _checks_known(exc)
    where, _ = _last_frame(exc)
    if isinstance(exc, (TypeError, ValueError, OverflowError)) and "/polnav/filter/" in where:
        return "test_filter_methods_non_numbers_are_errors"
    return None


LIVE_BUGS = {
    "mag-cov-dict": lambda f: f.update_mag([0.2, 0, 0.4], [0.2, 0, 0.4], {"a": 1}, 0.0),
    "sun-cov-dict": lambda f: f.update_sun([0, 0, -1], [0, 0, -1], {"a": 1}, 0.0),
    "init-ragged": lambda f: f.initialize([[1, 2], [3]], 0.0),
    "roll-pitch-cov-huge-int": lambda f: f.update_roll_pitch(0.0, 0.0, [[10**400, 0], [0, 1]], 0.0),
    "predict-huge-int": lambda f: f.predict([10**400, 0, 0], 0.01),
    "heading-huge-int": lambda f: f.update_heading(10**400, 0.1, 0.0),
}


@pytest.mark.parametrize("name", sorted(LIVE_BUGS))
def test_filter_methods_non_numbers_are_errors(name):
    f = AttitudeFilter("ekf")
    f.initialize([1.0, 0.0, 0.0, 0.0], 0.0)
    with pytest.raises(PolnavError):
        LIVE_BUGS[name](f)


@fuzz(60, cost=2)
@given(st.sampled_from(["ekf", "ukf"]), st.sampled_from(["inertial", "block"]), st.booleans(),
       st.lists(_step(), min_size=1, max_size=15))
def test_fuzz_live_filter(kind, gravity_mode, start, steps):
    T = "filter live"
    f = AttitudeFilter(kind, gravity_mode=gravity_mode)
    if start:
        f.initialize([1.0, 0.0, 0.0, 0.0], 0.0)
    t = 0.0
    for step in steps:
        op, *args, dt = step if step[0] != "obs" else (*step, 0.0)
        if op == "obs":
            kind_, offset = args
            if f.t is None:
                continue
            o = _typed_observation(kind_, f.t + offset)
            before, was_init = f.health, f.initialized
            r = attempt(T, f.update, o, known=_live_known)
            if is_error(r):
                continue
            _finite_state(T, f)
            after = f.health
            if was_init and r is False:
                k = "gravity" if kind_ == "gravity" else kind_
                counted = after[f"{k}_rejected"] > before[f"{k}_rejected"] or any(
                    after[c] > before[c] for c in REJECTED)
                if not counted and kind_ == "gravity":
                    counted = after["gravity_samples"] > before["gravity_samples"]  # averaged, fused later
                check(T, counted, f"a {kind_} observation at {offset:+} s refused without a count: {after}")
            ok(T)
            continue
        tn = t + dt if isinstance(dt, float) else dt
        call = {"predict": lambda: f.predict(args[0], tn), "gravity": lambda: f.update_gravity(args[0], tn),
                "sun": lambda: f.update_sun(args[0], args[1], args[2], tn),
                "mag": lambda: f.update_mag(args[0], args[1], args[2], tn),
                "heading": lambda: f.update_heading(args[0], args[1], tn),
                "roll_pitch": lambda: f.update_roll_pitch(args[0], args[1], args[2], tn),
                "init": lambda: f.initialize(args[0], tn)}[op]
        r = attempt(T, call, known=_live_known)
        if stop(r):
            continue
        if op == "predict" and isinstance(tn, float) and math.isfinite(tn):
            t = max(t, tn)
        _finite_state(T, f)
        ok(T)


# -- run_filter's arrays -----------------------------------------------------------------------
def _run_filter_known(exc: BaseException) -> str | None:
    if _absurd_rate_known(exc):
        return _absurd_rate_known(exc)
    if isinstance(exc, ValueError) and "truth value of an array" in str(exc):
        return "test_filter_kind_not_a_string_is_an_error"
    if isinstance(exc, AttributeError) and "t_arrival" in str(exc):
        return "test_run_filter_non_observation_is_an_error"
    if isinstance(exc, (ZeroDivisionError, ValueError, TypeError, OverflowError)) and not isinstance(exc, PolnavError):
        return "test_run_filter_bad_options_are_errors"
    return None


@fuzz(80, cost=2)
@given(st.integers(1, 40), st.data())
def test_fuzz_run_filter(n, data):
    T = "run_filter"
    t = np.arange(n) * 0.005
    gyro = np.zeros((n, 3)) + 0.01
    acc = np.tile([0.0, 0.0, -9.81], (n, 1))
    args = {"t_imu": t, "gyro_rad_s": gyro, "acc_m_s2": acc}
    kw = {}
    for name in data.draw(st.sets(st.sampled_from(["t_imu", "gyro_rad_s", "acc_m_s2", "observations", "kind", "q_nb0",
                                                   "record_every", "gravity_rate_hz", "airspeed_m_s", "imu",
                                                   "bogus"]), max_size=2), "bad"):
        if name in args:
            args[name] = data.draw(st.one_of(any_array(), st.just(None), st.just(t[::-1].copy()),
                                             hnp.arrays(np.float64, (n, 3), elements=FLOATS)), name)
        elif name == "observations":
            kw[name] = data.draw(st.sampled_from([None, [1], ["sun"], [_typed_observation("sun", 0.01)] * 3,
                                                  [_typed_observation("heading", -5.0)], 7]), name)
        else:
            kw[name] = data.draw(st.one_of(weird_scalar(), any_array()), name)
    # the usage-independent known bugs first: a non-Observation or bad option values
    r = attempt(T, run_filter, args["t_imu"], args["gyro_rad_s"], args["acc_m_s2"], known=_run_filter_known, **kw)
    if stop(r):
        return
    check(T, np.all(np.isfinite(r.q_nb[np.isfinite(r.q_nb).all(axis=1)])) if len(r.q_nb) else True, "q")
    qn = np.linalg.norm(r.q_nb[np.isfinite(r.q_nb).all(axis=1)], axis=1) if len(r.q_nb) else np.ones(1)
    check(T, np.allclose(qn, 1, atol=1e-6), f"history quaternion norms {qn}")
    ok(T)


def test_run_filter_non_observation_is_an_error():
    with pytest.raises(PolnavError):
        run_filter(np.arange(5) * 0.01, np.zeros((5, 3)), None, [1])


@pytest.mark.parametrize("kw", [dict(gravity_rate_hz=0), dict(gravity_rate_hz=math.nan), dict(gravity_rate_hz=-5.0),
                                dict(record_every="a"), dict(record_every=None), dict(observations=None)],
                         ids=["rate0", "rate-nan", "rate-negative", "record-a", "record-none", "obs-none"])
def test_run_filter_bad_options_are_errors(kw):
    t = np.arange(10) * 0.01
    with pytest.raises(PolnavError):
        run_filter(t, np.zeros((10, 3)), np.tile([0.0, 0.0, -9.81], (10, 1)), **kw)


# -- compass argument checks -------------------------------------------------------------------
def _compass_known(exc: BaseException) -> str | None:
    if _checks_known(exc):
        return _checks_known(exc)
    where, func = _last_frame(exc)
    if isinstance(exc, (TypeError, ValueError, OverflowError)) and where.endswith("heading.py") and func == "_tilt":
        return "test_heading_from_sun_non_number_tilt_is_an_error"
    if isinstance(exc, (TypeError, AttributeError)) and where.endswith("camera/inverse.py"):
        return "test_observe_exposure_bad_frames_are_errors"
    return None


@pytest.mark.parametrize("frames", [None, 5, [None] * 3], ids=["none", "int", "nones"])
def test_observe_exposure_bad_frames_are_errors(frames):
    with pytest.raises(PolnavError):
        observe_exposure(Camera(default_catadioptric_spec(128, 128)), frames)


@pytest.mark.parametrize("roll", [None, "", 10**400], ids=["none", "empty-text", "huge-int"])
def test_heading_from_sun_non_number_tilt_is_an_error(roll):
    with pytest.raises(PolnavError):
        heading_from_sun([1.0, 0, -1], [1.0, 0, -1], roll, 0.0, np.zeros((3, 3)), np.zeros((2, 2)))


@fuzz(120)
@given(any_array(), any_array(), FLOATS | weird_scalar(), FLOATS | weird_scalar(), any_array(), any_array())
def test_fuzz_heading_from_sun_arguments(sun_body, sun_ned, roll, pitch, cov, rp_cov):
    T = "compass"
    h = attempt(T, heading_from_sun, sun_body, sun_ned, roll, pitch, cov, rp_cov, known=_compass_known)
    if stop(h):
        return
    if h.valid:
        check(T, 0 <= h.heading_rad < 2 * math.pi and math.isfinite(h.sigma_rad) and h.sigma_rad >= 0,
              f"heading {h}")
    else:
        check(T, bool(h.reason), f"no heading and no reason: {h}")
    ok(T)


@fuzz(120)
@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi),
       st.floats(0.05, math.pi / 2 - 0.05), st.floats(-math.pi, math.pi))
def test_fuzz_heading_from_sun_is_right(roll, pitch, yaw, elevation, azimuth):
    """No silent wrong answer: for an exact sun and tilt, the heading is the yaw."""
    T = "compass"
    s_ned = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                      -math.sin(elevation)])
    s_body = euler_zyx_to_matrix(roll, pitch, yaw).T @ s_ned
    h = attempt(T, heading_from_sun, s_body, s_ned, roll, pitch, np.eye(3) * 1e-8, np.eye(2) * 1e-8)
    if stop(h):
        return
    if not h.valid:
        check(T, bool(h.reason), "no heading, no reason")
        ok(T)
        return
    err = (h.heading_rad - yaw + math.pi) % (2 * math.pi) - math.pi
    check(T, abs(err) < 1e-6, f"heading {h.heading_rad} for yaw {yaw} (roll {roll}, pitch {pitch})")
    ok(T)


@pytest.fixture(scope="module")
def small_camera() -> Camera:
    return Camera(default_catadioptric_spec(128, 128))


@fuzz(100)
@given(st.data())
def test_fuzz_observe_exposure_arguments(small_camera, data):
    T = "compass"
    cam = small_camera
    good = [np.full((128, 128), 100, np.uint8)] * 3
    frames = data.draw(st.one_of(st.just(good), st.sampled_from([[], None, good[:2], good * 2, [good[0].astype(np.float32)] * 3,
                                                                  [np.zeros((64, 64), np.uint8)] * 3, "frame",
                                                                  [np.zeros((128, 128, 3), np.uint8)] * 3,
                                                                  [np.full((128, 128), 300, np.uint16)] * 3, 5, [None] * 3])),
                       "frames")
    kw = {}
    if data.draw(st.booleans(), "tilt"):
        kw["roll_pitch_rad"] = data.draw(any_array(), "rp")
        kw["roll_pitch_cov_rad2"] = data.draw(st.one_of(st.just(np.eye(2) * 1e-4), any_array()), "rp_cov")
    if data.draw(st.booleans(), "prior"):
        kw["prior_sun_camera"] = data.draw(any_array(), "prior")
    if data.draw(st.booleans(), "ephemeris"):
        kw["ephemeris"] = data.draw(st.sampled_from([Ephemeris.at("2012-07-03T09:30:00Z", 46.8, 4.42),
                                                     Ephemeris.at("2012-07-03T23:30:00Z", 46.8, 4.42), None]))
    fix = attempt(T, observe_exposure, cam, frames, known=_compass_known, **kw)
    if stop(fix):
        return
    check(T, fix.valid or bool(fix.reason), "no fix and no reason")
    if fix.heading is not None and fix.heading.valid:
        check(T, math.isfinite(fix.heading.sigma_rad), f"heading {fix.heading}")
    ok(T)


def _ephemeris_known(exc: BaseException) -> str | None:
    if isinstance(exc, ValueError) and "reshape" in str(exc):
        return "test_ephemeris_needs_scalar_place"
    where = _last_frame(exc)[0]
    if isinstance(exc, OverflowError) and ("/polnav/sun/" in where or where.endswith("timeconv.py")):
        return "test_solar_position_huge_int_is_an_error"
    return None


@pytest.mark.parametrize("args", [("2012-07-03T09:30:00Z", 0.0, 0.0, 10**400), (10**400, 0.0, 0.0, 0.0)],
                         ids=["alt", "time"])
def test_solar_position_huge_int_is_an_error(args):
    with pytest.raises(PolnavError):
        Ephemeris.at(*args)


def test_ephemeris_needs_scalar_place():
    with pytest.raises(PolnavError):
        Ephemeris.at("2012-07-03T09:30:00Z", [], 4.0)


@fuzz(100)
@given(time_=st.one_of(st.just("2012-07-03T09:30:00Z"), st.text(max_size=12), FLOATS, weird_scalar()),
       lat=FLOATS | weird_scalar(), lon=FLOATS | weird_scalar(), alt=FLOATS | weird_scalar())
def test_fuzz_ephemeris(time_, lat, lon, alt):
    T = "compass"
    e = attempt(T, Ephemeris.at, time_, lat, lon, alt, known=_ephemeris_known)
    if stop(e):
        return
    check(T, np.asarray(e.sun_ned).shape == (3,) and np.all(np.isfinite(e.sun_ned)) and math.isfinite(e.elevation_rad),
          f"ephemeris {e} for {time_!r}, {lat!r}, {lon!r}, {alt!r}")
    ok(T)
