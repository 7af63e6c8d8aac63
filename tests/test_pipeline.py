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
    ImuSample,
    Pipeline,
    _GravityBlock,
    imu_samples,
    merge_sources,
    run_filter,
)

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
    h4 = run_filter(t, gyro, acc, obs, gravity_rate_hz=50.0)
    for h in (h2, h3, h4):
        np.testing.assert_array_equal(h.q_nb, h1.q_nb)
        np.testing.assert_array_equal(h.P, h1.P)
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
