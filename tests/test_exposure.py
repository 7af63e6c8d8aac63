"""One exposure through the compass, and the typed observations it hands the filter."""

from __future__ import annotations

import numpy as np
import pytest

from polnav.camera.camera import Camera
from polnav.camera.presets import default_fisheye_spec
from polnav.camera.render import NoiseSpec, Scene, render_frames
from polnav.compass.exposure import Ephemeris, observe_exposure
from polnav.errors import PolnavError
from polnav.geometry import euler_zyx_to_matrix
from polnav.observations import RollPitchObservation, SunObservation
from polnav.sky.rayleigh import RayleighSky

TIME, LAT, LON = "2012-07-05T10:00:00Z", 66.0, 18.0


@pytest.fixture(scope="module")
def shot():
    cam = Camera(default_fisheye_spec(612, 512, bit_depth=12))
    eph = Ephemeris.at(TIME, LAT, LON)
    R_nb = euler_zyx_to_matrix(*np.deg2rad([6.0, -4.0, 40.0]))
    frames = render_frames(cam, Scene(RayleighSky(), eph.sun_ned, R_nb), NoiseSpec("sensor"), rng=3).frames
    return cam, eph, R_nb, frames


def test_the_fix_turns_into_body_once_and_its_observations_carry_full_covariances(shot):
    cam, eph, R_nb, frames = shot
    fix = observe_exposure(cam, frames, ephemeris=eph)
    assert fix.valid and not fix.ambiguous and fix.heading.valid
    R = cam.R_body_camera
    np.testing.assert_allclose(fix.cov_body, R @ fix.sun.cov_camera @ R.T)
    sun, rp = fix.observations(t=2.0, t_arrival=2.05)
    head = fix.heading_observation(t=2.0)
    assert head.heading_rad == fix.heading.heading_rad and head.var_rad2 == pytest.approx(fix.heading.sigma_rad**2)
    assert isinstance(sun, SunObservation) and isinstance(rp, RollPitchObservation)
    assert (sun.t, sun.t_arrival, rp.t, rp.t_arrival) == (2.0, 2.05, 2.0, 2.05)
    np.testing.assert_array_equal(sun.sun_ned, eph.sun_ned / np.linalg.norm(eph.sun_ned))
    np.testing.assert_allclose(rp.cov_rad2, fix.horizon.cov, rtol=1e-12)  # the full 2x2, not two sigmas
    # the sun in body agrees with the truth within the reported covariance (4 sigma)
    truth = R_nb.T @ eph.sun_ned
    err = np.arccos(np.clip(sun.sun_body @ truth, -1, 1))
    assert err < 4 * np.sqrt(np.linalg.eigvalsh(sun.cov_body)[-1])
    d = truth - sun.sun_body
    assert d @ np.linalg.pinv(sun.cov_body) @ d < 25.0


def test_no_ephemeris_gives_no_sun_observation_and_night_gives_nothing(shot):
    cam, eph, _, frames = shot
    fix = observe_exposure(cam, frames)
    assert fix.valid and fix.heading is None
    assert [o.kind for o in fix.observations(0.0)] == ["roll_pitch"]
    night = Ephemeris(np.array([0.0, 0.6, 0.8]), float(np.arcsin(-0.8)))
    dark = observe_exposure(cam, frames, ephemeris=night)
    assert not dark.valid and dark.reason.startswith("night") and dark.observations(0.0) == []


def test_without_a_horizon_or_a_given_tilt_there_is_no_heading_and_a_given_tilt_widens_sigma():
    """A narrow pinhole looking up sees no horizon: no assumed level flight, so no heading until
    the tilt is given, and then the tilt's uncertainty is in the heading's sigma."""
    from polnav.camera.presets import default_pinhole_spec

    cam = Camera(default_pinhole_spec(612, 512, bit_depth=12))
    eph = Ephemeris.at(TIME, LAT, LON)
    R_nb = euler_zyx_to_matrix(*np.deg2rad([20.0, 5.0, 80.0]))
    frames = render_frames(cam, Scene(RayleighSky(), eph.sun_ned, R_nb), NoiseSpec("sensor"), rng=1).frames
    blind = observe_exposure(cam, frames, ephemeris=eph)
    assert not blind.horizon.valid and blind.heading is None
    assert "roll/pitch" in blind.reason
    tilt = np.deg2rad([20.0, 5.0])
    sharp = observe_exposure(cam, frames, ephemeris=eph, roll_pitch_rad=tilt, roll_pitch_cov_rad2=np.zeros((2, 2)))
    loose = observe_exposure(cam, frames, ephemeris=eph, roll_pitch_rad=tilt,
                             roll_pitch_cov_rad2=np.diag(np.deg2rad([2.0, 2.0]) ** 2))
    assert sharp.heading.valid and loose.heading.valid
    assert loose.heading.sigma_rad > 10 * sharp.heading.sigma_rad
    err = np.angle(np.exp(1j * (sharp.heading.heading_rad - np.deg2rad(80.0))))
    assert abs(err) < 4 * sharp.heading.sigma_rad
    with pytest.raises(PolnavError, match="go together"):
        observe_exposure(cam, frames, ephemeris=eph, roll_pitch_rad=tilt)


def test_a_small_level_camera_keeps_its_horizon():
    """Level, the default fisheye's ground is a ring 2.5 deg wide at its rim: a 306x256 frame's
    lattice of every third sample misses it, so the horizon reads a finer one (HORIZON_SAMPLES)."""
    cam = Camera(default_fisheye_spec(306, 256))
    for k, (roll, pitch) in enumerate(((0.0, 0.0), (0.5, -0.8), (-1.0, 0.3))):
        eph = Ephemeris.at("2012-07-05T09:00:00Z", 46.8, 4.4 + 10 * k)
        R_nb = euler_zyx_to_matrix(*np.deg2rad([roll, pitch, 70.0 * k]))
        frames = render_frames(cam, Scene(RayleighSky(), eph.sun_ned, R_nb), NoiseSpec("sensor"), rng=k).frames
        fix = observe_exposure(cam, frames, ephemeris=eph)
        assert fix.horizon.valid and fix.heading.valid, fix.reason
        e = np.rad2deg([fix.horizon.roll_rad, fix.horizon.pitch_rad]) - [roll, pitch]
        assert np.all(np.abs(e) < 1.0)
