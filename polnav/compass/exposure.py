"""One exposure through the whole compass: raw frames to Stokes, the sun axis, the polarization
horizon, the sun/anti-sun choice and, given the ephemeris, the heading; and from that result the
typed observations the filter takes (:mod:`polnav.observations`).

Frames (docs/conventions.md): the sun fix is estimated in the camera frame and turned into the
body frame once, ``s_body = R_body_camera s_camera``, ``C_body = R_body_camera C_camera
R_body_camera^T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.camera.camera import Camera
from polnav.camera.inverse import stokes_lattice
from polnav.compass.ambiguity import SunChoice, resolve_sun, up_in_camera
from polnav.compass.heading import NIGHT_ELEVATION_DEG, HeadingFix, heading_from_sun
from polnav.compass.horizon import HorizonFix, estimate_roll_pitch
from polnav.compass.sun_vector import SunFix, estimate_sun_vector, sample_step
from polnav.checks import number, vector
from polnav.errors import PolnavError
from polnav.observations import HeadingObservation, Observation, RollPitchObservation, SunObservation
from polnav.sun import solar_position

__all__ = ["HORIZON_SAMPLES", "CompassFix", "Ephemeris", "observe_exposure"]

#: The polarization horizon reads a lattice of at least about this many samples: the sun
#: estimator's own when it has as many (from 612x512 up), else a finer one. A level camera's
#: ground lies in a thin ring at the rim of the default 185 deg fisheye, a few samples of a
#: coarse lattice (a 306x256 frame's every third sample misses it; docs/compass.md).
HORIZON_SAMPLES = 30_000


@dataclass(frozen=True)
class Ephemeris:
    """Where the sun is for the exposure: unit NED vector and elevation (radians)."""

    sun_ned: NDArray[np.float64]
    elevation_rad: float

    @classmethod
    def at(cls, time: object, lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> Ephemeris:
        """The solar position (:func:`polnav.sun.solar_position`) at one time and place."""
        pos = solar_position(time, number(lat_deg, "lat_deg", -90.0, 90.0), number(lon_deg, "lon_deg", -180.0, 180.0),
                             alt_m=number(alt_m, "alt_m", -1000.0, 100000.0))
        return cls(np.asarray(pos.sun_ned, float).reshape(3), float(np.deg2rad(pos.elevation_deg)))

    @property
    def is_night(self) -> bool:
        """The sun below :data:`~polnav.compass.heading.NIGHT_ELEVATION_DEG`."""
        return bool(np.rad2deg(self.elevation_rad) < NIGHT_ELEVATION_DEG)


@dataclass(frozen=True)
class CompassFix:
    """What the compass found in one exposure.

    ``sun``: the estimator's fix (the unsigned axis in the camera frame); ``choice``: the signed
    sun in the camera frame and whether sun and anti-sun are still ``ambiguous`` (None without a
    sun fix); ``horizon``: roll/pitch from the polarization horizon; ``heading``: from the signed
    sun and the ephemeris (None without both); ``reason``: why there is no sun fix or no heading
    (None when both are there)."""

    sun: SunFix | None
    choice: SunChoice | None
    horizon: HorizonFix | None
    heading: HeadingFix | None
    ephemeris: Ephemeris | None
    R_body_camera: NDArray[np.float64]
    reason: str | None

    @property
    def valid(self) -> bool:
        """A sun fix was found (its sign may still be ambiguous)."""
        return self.choice is not None

    @property
    def ambiguous(self) -> bool:
        """Sun and anti-sun are not told apart (or there is no sun fix)."""
        return self.choice is None or self.choice.ambiguous

    @property
    def sun_camera(self) -> NDArray[np.float64] | None:
        """The signed sun direction in the camera frame (unit), or None."""
        return None if self.choice is None else self.choice.sun_camera

    @property
    def sun_body(self) -> NDArray[np.float64] | None:
        """The signed sun direction in the body frame (unit), or None."""
        return None if self.choice is None else self.R_body_camera @ self.choice.sun_camera

    @property
    def cov_body(self) -> NDArray[np.float64] | None:
        """The sun direction's covariance in the body frame (rank 2, rad^2), or None."""
        if self.choice is None or self.sun is None:
            return None
        R = self.R_body_camera
        return R @ self.sun.cov_camera @ R.T

    def sun_observation(self, t: float, t_arrival: float | None = None) -> SunObservation | None:
        """The sun fix as the filter's observation at exposure time ``t`` (s, IMU clock), or None
        when there is no fix, its sign is ambiguous (an axis is not a direction) or the
        ephemeris is unknown."""
        if self.ambiguous or self.ephemeris is None:
            return None
        return SunObservation(t=t, t_arrival=t if t_arrival is None else t_arrival, sun_body=self.sun_body,
                              cov_body=self.cov_body, sun_ned=self.ephemeris.sun_ned)

    def roll_pitch_observation(self, t: float, t_arrival: float | None = None) -> RollPitchObservation | None:
        """The polarization horizon's roll/pitch with its full 2x2 covariance, or None."""
        h = self.horizon
        if h is None or not h.valid:
            return None
        return RollPitchObservation(t=t, t_arrival=t if t_arrival is None else t_arrival,
                                    roll_pitch_rad=np.array([h.roll_rad, h.pitch_rad]), cov_rad2=h.cov)

    def heading_observation(self, t: float, t_arrival: float | None = None) -> HeadingObservation | None:
        """The heading with its sigma (sun, ephemeris and the tilt's uncertainty), or None (also
        when its sigma is 0, an exactness no observation can claim). Not among
        :meth:`observations`: it is derived from the sun and the tilt they already give."""
        h = self.heading
        if h is None or not h.valid or not h.sigma_rad > 0:
            return None
        return HeadingObservation(t=t, t_arrival=t if t_arrival is None else t_arrival, heading_rad=h.heading_rad,
                                  var_rad2=h.sigma_rad**2)

    def observations(self, t: float, t_arrival: float | None = None) -> list[Observation]:
        """Every observation this exposure gives (sun, roll/pitch), for the filter."""
        obs = (self.sun_observation(t, t_arrival), self.roll_pitch_observation(t, t_arrival))
        return [o for o in obs if o is not None]


def observe_exposure(camera: Camera, frames: list[np.ndarray], *, ephemeris: Ephemeris | None = None,
                     roll_pitch_rad: ArrayLike | None = None, roll_pitch_cov_rad2: ArrayLike | None = None,
                     prior_sun_camera: ArrayLike | None = None) -> CompassFix:
    """The compass on one exposure's raw frames (a DoFP mosaic, or one image per polarizer angle).

    ``roll_pitch_rad`` (2,) with its 2x2 covariance ``roll_pitch_cov_rad2``: the body's tilt
    (from the filter or the autopilot), for the sun/anti-sun choice and the heading. Without
    them the polarization horizon's roll/pitch and covariance are used; without a horizon in
    view either there is no heading (the reason says so) and sun/anti-sun is told by brightness
    alone. ``prior_sun_camera``: a predicted sun direction in the camera frame that decides the
    sign."""
    R = np.asarray(camera.R_body_camera, dtype=np.float64)
    if (roll_pitch_rad is None) != (roll_pitch_cov_rad2 is None):
        raise PolnavError("roll_pitch_rad and roll_pitch_cov_rad2 go together (the tilt and its uncertainty)")
    if roll_pitch_rad is not None:
        tilt = RollPitchObservation(t=0.0, roll_pitch_rad=roll_pitch_rad, cov_rad2=roll_pitch_cov_rad2)
    if prior_sun_camera is not None:
        prior_sun_camera = vector(prior_sun_camera, 3, "prior_sun_camera", unit=True)
    if ephemeris is not None and ephemeris.is_night:
        reason = (f"night: the sun is {np.rad2deg(ephemeris.elevation_rad):.1f} deg high "
                  f"(below {NIGHT_ELEVATION_DEG:g})")
        return CompassFix(None, None, None, None, ephemeris, R, reason)
    # interpolated DoFP channels (a superpixel's four analyzers look along four rays), at the
    # estimator's candidates only; the horizon reads the same lattice when it is fine enough
    # (docs/compass.md)
    step = sample_step(camera.height, camera.width, 3 if camera.is_dofp else 1)
    img = stokes_lattice(camera, frames, step)
    horizon_step = min(step, max(1, int(np.sqrt(camera.height * camera.width / HORIZON_SAMPLES))))
    horizon = estimate_roll_pitch(img if horizon_step == step else stokes_lattice(camera, frames, horizon_step), R)
    if roll_pitch_rad is None and horizon.valid:
        tilt = RollPitchObservation(t=0.0, roll_pitch_rad=[horizon.roll_rad, horizon.pitch_rad], cov_rad2=horizon.cov)
    elif roll_pitch_rad is None:
        tilt = None
    fix = estimate_sun_vector(img)
    if not fix.valid:
        return CompassFix(fix, None, horizon, None, ephemeris, R, fix.reason)
    up = None if tilt is None else up_in_camera(*tilt.roll_pitch_rad, R)
    choice = resolve_sun(fix.sun_camera, img, prior_camera=prior_sun_camera, up_camera=up,
                         sun_elevation_rad=None if ephemeris is None or up is None else ephemeris.elevation_rad)
    heading, reason = None, None
    if ephemeris is not None and tilt is None:
        reason = ("no heading: no roll/pitch (the polarization horizon is not in view); "
                  "give the body's roll and pitch with their uncertainty")
    elif ephemeris is not None and choice.ambiguous:
        reason = "no heading: sun and anti-sun are not told apart"
    elif ephemeris is not None:
        heading = heading_from_sun(R @ choice.sun_camera, ephemeris.sun_ned, *tilt.roll_pitch_rad,
                                   cov_body=R @ fix.cov_camera @ R.T, roll_pitch_cov=tilt.cov_rad2)
        reason = heading.reason
    return CompassFix(fix, choice, horizon, heading, ephemeris, R, reason)

