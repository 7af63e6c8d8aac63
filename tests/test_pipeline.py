"""The pipeline: timed sources merged by arrival into the filter, the IMU clock driving."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.filter import AttitudeFilter
from polnav.observations import SunObservation
from polnav.pipeline import (
    FrameEvent,
    ImuBlock,
    ImuSample,
    Pipeline,
    _GravityBlock,
    gravity_block,
    imu_blocks,
    imu_samples,
    merge_sources,
    run_filter,
)
from polnav.sim import heading_observations, simulate_flight, sun_observations

#: compiled runs against the filter sample by sample (docs/filter.md): the attitude, bias and
#: correction (rad, rad/s) within ATOL, the covariance within RTOL of sqrt(P_ii P_jj), an
#: innovation's NIS and test ratio within RTOL; rounding gives about 1e-13 and 1e-15
ATOL, RTOL = 1e-9, 1e-9

SUN_NED = np.array([0.55, 0.35, -0.757]) / np.linalg.norm([0.55, 0.35, -0.757])


def _spin(n: int = 400, rate_hz: float = 200.0, w=(0.2, -0.1, 0.3)):
    """A constant body rate: exact attitude, exact gyro, gravity in body."""
    t = np.arange(n) / rate_hz
    w = np.asarray(w, float)
    R = Rotation.from_rotvec(t[:, None] * w[None, :])  # body to NED, starting level
    gyro = np.tile(w, (n, 1))
    acc = R.inv().apply([0.0, 0.0, -9.80665])  # specific force: minus gravity, in body
    return t, gyro, acc, R


def _sun_obs(t, R, every=20, latency=0.0, sigma=1e-3):
    out = []
    for k in range(0, len(t), every):
        s_body = R[k].inv().apply(SUN_NED)
        B = np.eye(3) - np.outer(s_body, s_body)
        out.append(SunObservation(t=float(t[k]), t_arrival=float(t[k]) + latency, sun_body=s_body,
                                  cov_body=sigma**2 * B, sun_ned=SUN_NED))
    return out


def assert_same_run(ha, hb):
    """Two runs' histories and health the same within ATOL and RTOL (rows and counts exactly)."""
    a, b = ha.to_arrays(), hb.to_arrays()
    np.testing.assert_array_equal(a["t"], b["t"])
    for key in ("q_nb", "gyro_bias", "gyro_sensitivity"):
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=ATOL)
    d = np.einsum("kii->ki", b["P"])
    assert np.all(np.abs(a["P"] - b["P"]) <= RTOL * np.sqrt(d[:, :, None] * d[:, None, :]))
    for key in ("innov_t", "innov_kind", "accepted"):
        np.testing.assert_array_equal(a[key], b[key])
    for key in ("innov", "innov_var"):
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=ATOL)
    for key in ("nis", "test_ratio"):
        np.testing.assert_allclose(a[key], b[key], rtol=RTOL)
    counts = ({k: v for k, v in h.health.items() if not k.endswith("ratio")} for h in (ha, hb))
    assert next(counts) == next(counts)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 10), min_size=1, max_size=20), st.lists(st.floats(0, 10), max_size=20))
def test_merge_is_ordered_by_arrival_and_keeps_every_event(imu_times, obs_times):
    imu = [ImuSample(t, np.zeros(3)) for t in sorted(imu_times)]
    obs = [SunObservation(t=t, sun_body=[0, 0, -1.0], cov_body=np.eye(3), sun_ned=[0, 0, -1.0])
           for t in sorted(obs_times)]
    merged = list(merge_sources(imu, obs))
    assert len(merged) == len(imu) + len(obs)
    keys = [(e.t_arrival, isinstance(e, ImuSample)) for e in merged]
    assert keys == sorted(keys)  # by time; at a tie the observation before the IMU sample it releases


def test_observations_are_fused_when_the_imu_time_reaches_their_arrival():
    t, gyro, acc, R = _spin()
    obs = _sun_obs(t, R, every=40, latency=0.1)
    f = AttitudeFilter("ekf", history_every=1)
    f.initialize(R[0].as_quat(scalar_first=True), t=0.0)
    pipe = Pipeline(f)
    arrived = []
    for ev in merge_sources(imu_samples(t, gyro), obs):
        pipe.push(ev)
        if isinstance(ev, ImuSample):
            arrived.append((ev.t, pipe.counts["observations"]))
    # every observation with t_arrival <= the last IMU time was taken, none earlier than its arrival
    for ti, n in arrived:
        assert n == sum(o.t_arrival <= ti for o in obs)
    assert pipe.counts["fused"] == pipe.counts["observations"] > 0
    assert f.health["delayed"] == pipe.counts["observations"]  # each one fused at its own, earlier time


def test_a_list_a_generator_and_one_merged_stream_give_the_same_filter():
    """The filter cannot tell how the events came: arrays, lists, a single pre-merged stream."""
    t, gyro, acc, R = _spin()
    obs = _sun_obs(t, R, latency=0.05)

    def run(*sources):
        f = AttitudeFilter("ekf", history_every=1)
        return Pipeline(f, gravity_every=4).run(*sources)

    h1 = run(imu_samples(t, gyro, acc), obs)
    h2 = run(list(imu_samples(t, gyro, acc)), iter(obs))
    h3 = run(merge_sources(imu_samples(t, gyro, acc), obs))
    for h in (h2, h3):
        np.testing.assert_array_equal(h.q_nb, h1.q_nb)
        np.testing.assert_array_equal(h.P, h1.P)
    assert_same_run(run_filter(t, gyro, acc, obs, gravity_rate_hz=50.0), h1)  # (compiled runs)
    err = (Rotation.from_quat(h1.q_nb[-1], scalar_first=True) * R[-1].inv()).magnitude()
    assert np.rad2deg(err) < 0.05


def test_gravity_block_is_the_first_order_rotated_mean():
    """Against an independent exact rotation: each sample turned into the frame of the block's
    last one by the gyro's rotation since it agrees with the first-order mean to second order."""
    rng = np.random.default_rng(0)
    k, dt = 8, 0.005
    w = rng.normal(0, 1.0, (k, 3))
    a = rng.normal(0, 9.8, (k, 3))
    g = _GravityBlock(k)
    out = None
    for i in range(k):
        out = g.add(ImuSample(i * dt, w[i], a[i], 10.0 + i))
    assert out is not None
    mean, v = out
    exact = []
    for i in range(k):
        rot = Rotation.identity()
        for j in range(i, k - 1):  # body(i) -> body(k-1): the rotations of the samples after i
            rot = Rotation.from_rotvec(w[j] * dt) * rot
        exact.append(rot.inv().apply(a[i]))
    turn = np.linalg.norm(w, axis=1).max() * dt * (k - 1)
    np.testing.assert_allclose(mean, np.mean(exact, axis=0), atol=9.8 * 4 * turn**2)
    assert v == pytest.approx(np.mean(10.0 + np.arange(k)))


def test_frames_go_through_the_compass_stage_and_bad_events_are_refused():
    t, gyro, acc, R = _spin(n=100)
    seen = []

    def compass(ev: FrameEvent):
        seen.append(ev.t)
        return _sun_obs(np.array([ev.t]), R[[int(round(ev.t * 200))]], every=1)

    f = AttitudeFilter("ekf")
    f.initialize(R[0].as_quat(scalar_first=True), t=0.0)
    frames = [FrameEvent(tk, [np.zeros((2, 2), np.uint8)], tk + 0.02) for tk in (0.1, 0.2, 0.3)]
    pipe = Pipeline(f, compass=compass)
    pipe.run(imu_samples(t, gyro), frames)
    assert seen == [0.1, 0.2, 0.3] and pipe.counts["frames"] == 3 and pipe.counts["fused"] == 3
    with pytest.raises(PolnavError, match="without a compass"):
        Pipeline(AttitudeFilter("ekf")).push(frames[0])
    with pytest.raises(PolnavError, match="not a pipeline event"):
        pipe.push("gyro")
    with pytest.raises(PolnavError, match="gravity_every"):
        Pipeline(f, gravity_every=0)
    with pytest.raises(PolnavError, match="strictly increasing"):
        run_filter(t[::-1], gyro)


@pytest.mark.parametrize("kind, sensitivity", [("ekf", True), ("ekf", False), ("ukf", True), ("ukf", False)])
def test_run_filter_in_compiled_runs_is_the_filter_sample_by_sample(kind, sensitivity):
    """A flight's replay: late sun fixes (each fused at its time by a replay of the delay buffer),
    10 % outliers (gated, and a realignment), a start from the observations (the samples before
    it kept), late heading fixes and the inertial gravity average in blocks of 8."""
    fl = simulate_flight(8.0, 200.0, seed=3)
    obs = list(sun_observations(fl, 10.0, seed=4, outlier_fraction=0.1, latency_s=0.04))
    obs += list(heading_observations(fl, 2.0, seed=5, latency_s=0.11))
    obs.sort(key=lambda o: o.t_arrival)
    kw = dict(kind=kind, record_every=4, gravity_rate_hz=25.0, estimate_gyro_sensitivity=sensitivity)
    block = run_filter(fl.t, fl.gyro_meas, fl.acc_meas, obs, **kw)
    f = AttitudeFilter(kind, history_every=4, estimate_gyro_sensitivity=sensitivity)
    per_sample = Pipeline(f, gravity_every=gravity_block(fl.t, 25.0)).run(
        imu_samples(fl.t, fl.gyro_meas, fl.acc_meas), obs)
    h = block.health
    assert h["delayed"] > 50 and h["sun_rejected"] > 3 and h["realignments"] > 0
    assert h["predict_before_init"] > 0 and h["heading_accepted"] > 0
    assert_same_run(block, per_sample)


@pytest.mark.parametrize("block_size, mode", [(1, "block"), (7, "block"), (10_000, "block"), (64, "inertial")])
def test_imu_blocks_are_the_imu_samples(block_size, mode):
    """Blocks of any size (merged with frames and observations by arrival) give the filter what
    the samples one by one give it: gravity with an airspeed (its compensation replayed from
    the delay buffer), frames through the compass."""
    fl = simulate_flight(4.0, 200.0, seed=6)
    speed = 15.0 + np.sin(fl.t)
    sun = list(sun_observations(fl, 5.0, seed=7, latency_s=0.05))
    frames = [FrameEvent(o.t, [np.zeros((2, 2), np.uint8)], o.t_arrival + 0.01) for o in sun[1::2]]
    by_t = {o.t: o for o in sun}

    def run(imu):
        f = AttitudeFilter("ekf", gravity_mode=mode, history_every=3)
        pipe = Pipeline(f, compass=lambda ev: [by_t[ev.t]], gravity_every=5)
        return pipe.run(imu, sun[0::2], frames), pipe.counts

    ha, ca = run(imu_blocks(fl.t, fl.gyro_meas, fl.acc_meas, speed, block_size=block_size))
    hb, cb = run(imu_samples(fl.t, fl.gyro_meas, fl.acc_meas, speed))
    assert ca == cb and ca["frames"] == len(frames)
    assert_same_run(ha, hb)


def test_gravity_block_over_arrays_is_the_per_sample_mean():
    """_GravityBlock.add_block on runs of any length, starting and ending inside blocks, with and
    without airspeeds, is add() sample by sample (both the compiled gravity_blocks: the state
    carried across runs)."""
    rng = np.random.default_rng(2)
    n, k = 60, 7
    t = np.cumsum(rng.uniform(0.002, 0.003, n))
    w, a, v = rng.normal(0, 1.0, (n, 3)), rng.normal(0, 9.8, (n, 3)), rng.uniform(10, 20, n)
    for speed in (v, None):
        ga, gb = _GravityBlock(k), _GravityBlock(k)
        got = []
        for lo, hi in ((0, 3), (3, 4), (4, 19), (19, 21), (21, 60)):
            ends, means, speeds = ga.add_block(t[lo:hi], w[lo:hi], a[lo:hi], None if speed is None else speed[lo:hi])
            got += [(lo + e, m, s) for e, m, s in zip(ends.tolist(), means, speeds)]
        want = [(i, *out) for i in range(n)
                if (out := gb.add(ImuSample(t[i], w[i], a[i], None if speed is None else v[i]))) is not None]
        assert [g[0] for g in got] == [g[0] for g in want] == list(range(k - 1, n, k))
        np.testing.assert_allclose([g[1] for g in got], [g[1] for g in want], rtol=1e-15, atol=1e-14)
        if speed is None:
            assert all(g[2] is None for g in got + want)
        else:
            np.testing.assert_allclose([g[2] for g in got], [g[2] for g in want], rtol=1e-15)


def test_an_imu_block_is_checked_like_imu_samples():
    with pytest.raises(PolnavError, match="strictly increasing"):
        ImuBlock(np.array([0.0, 0.0]), np.zeros((2, 3)))
    with pytest.raises(PolnavError, match="block_size"):
        next(imu_blocks([0.0], [[0.0, 0.0, 0.0]], block_size=0))
    assert ImuBlock(np.array([0.0, 0.1]), np.zeros((2, 3))).t_arrival == 0.1
