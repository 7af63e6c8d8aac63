"""Heading from a measured sun vector, the ephemeris and roll/pitch (closed form).

With ``R_nb = Rz(yaw) Ry(pitch) Rx(roll)`` (docs/conventions.md), the sun seen in the body, levelled by
roll and pitch, ``v = Ry(pitch) Rx(roll) s_body``, differs from the ephemeris sun ``s_ned`` only
by the turn about the vertical: ``yaw = azimuth(s_ned) - azimuth(v)`` with
``azimuth(x) = atan2(x_E, x_N)``. To first order its variance is ``J C J^T`` with
``J = -(-v_y, v_x, 0) / (v_x^2 + v_y^2) Ry Rx`` on the sun's covariance (and the roll/pitch
covariance through ``dv/d(roll, pitch)``): it grows as ``1 / cos^2(elevation)`` as the sun
nears the zenith, where heading is unobservable. The roll/pitch term is never left out: a
heading levelled by an assumed tilt carries that assumption's uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from polnav.checks import covariance, number, vector
from polnav.geometry import euler_zyx_to_matrix

__all__ = ["MIN_HORIZONTAL", "NIGHT_ELEVATION_DEG", "HeadingFix", "heading_from_sun"]

#: Below this sun elevation (civil twilight ends) there is no sun to steer by.
NIGHT_ELEVATION_DEG = -6.0
#: A levelled sun closer to the vertical than this (radians, as sin) gives no heading at all.
MIN_HORIZONTAL = 1e-6


@dataclass(frozen=True)
class HeadingFix:
    """``heading_rad`` in [0, 2 pi), from north toward east (the body's ZYX yaw), with its
    first-order standard deviation ``sigma_rad``; ``valid`` False with a ``reason`` when there
    is no heading."""

    valid: bool
    heading_rad: float = float("nan")
    sigma_rad: float = float("inf")
    reason: str | None = None


def _tilt(roll_rad: float, pitch_rad: float) -> tuple[float, float]:
    return (number(roll_rad, "roll_rad (in [-pi, pi])", -np.pi, np.pi),
            number(pitch_rad, "pitch_rad (in [-pi/2, pi/2])", -0.5 * np.pi, 0.5 * np.pi))


def heading_from_sun(sun_body: ArrayLike, sun_ned: ArrayLike, roll_rad: float, pitch_rad: float,
                     cov_body: ArrayLike, roll_pitch_cov: ArrayLike) -> HeadingFix:
    """Body yaw from the sun direction measured in the body frame (FRD), the ephemeris sun
    direction (NED) and the body's roll and pitch (radians), with the first-order sigma of both
    uncertainties: ``cov_body`` the 3x3 covariance of ``sun_body`` (full or rank 2, rad^2) and
    ``roll_pitch_cov`` the 2x2 covariance of (roll, pitch) (rad^2). Both are required: a heading
    levelled by an assumed attitude has the assumption's uncertainty (a zero matrix says the
    tilt is known exactly)."""
    s_b = vector(sun_body, 3, "sun_body", unit=True)
    s_n = vector(sun_ned, 3, "sun_ned", unit=True)
    roll_rad, pitch_rad = _tilt(roll_rad, pitch_rad)
    C_s = covariance(cov_body, 3, "cov_body")
    C_rp = covariance(roll_pitch_cov, 2, "roll_pitch_cov")
    if np.rad2deg(np.arcsin(np.clip(-s_n[2], -1, 1))) < NIGHT_ELEVATION_DEG:
        return HeadingFix(False, reason=f"night: the sun is below {NIGHT_ELEVATION_DEG:g} deg elevation")
    level = euler_zyx_to_matrix(roll_rad, pitch_rad, 0.0)  # Ry(pitch) Rx(roll)
    v = level @ s_b
    h2 = v[0] ** 2 + v[1] ** 2
    if h2 < MIN_HORIZONTAL**2 or s_n[0] ** 2 + s_n[1] ** 2 < MIN_HORIZONTAL**2:
        return HeadingFix(False, reason="the sun is at the zenith: heading is unobservable")
    yaw = np.mod(np.arctan2(s_n[1], s_n[0]) - np.arctan2(v[1], v[0]), 2 * np.pi)
    dyaw_dv = -np.array([-v[1], v[0], 0.0]) / h2
    J = dyaw_dv @ level
    # dv/droll = Ry dRx s, dv/dpitch = dRy Rx s (analytic derivatives of the levelling)
    cr, sr, cp, sp = np.cos(roll_rad), np.sin(roll_rad), np.cos(pitch_rad), np.sin(pitch_rad)
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    dRx = np.array([[0.0, 0.0, 0.0], [0.0, -sr, -cr], [0.0, cr, -sr]])
    dRy = np.array([[-sp, 0.0, cp], [0.0, 0.0, 0.0], [-cp, 0.0, -sp]])
    J_rp = np.array([dyaw_dv @ (Ry @ dRx @ s_b), dyaw_dv @ (dRy @ Rx @ s_b)])
    var = float(J @ C_s @ J) + float(J_rp @ C_rp @ J_rp)
    return HeadingFix(True, float(yaw), float(np.sqrt(max(var, 0.0))))
