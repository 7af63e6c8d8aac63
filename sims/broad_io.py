"""BROAD trials (Berlin Robust Orientation Estimation Assessment Dataset; Laidig, Caruso,
Cereatti, Seel, Data 6(7), 2021, CC BY 4.0): real IMU data with optical ground truth.

A trial is a MATLAB file (``scipy.io.loadmat``) with ``imu_gyr`` (rad/s), ``imu_acc`` (m/s^2),
``imu_mag`` (uT), ``opt_quat`` (the IMU's orientation in BROAD's z-up world frame, scalar-first,
NaN where the optical system lost track), ``opt_pos`` (m), ``movement`` (mask of the samples the
error metrics use) and ``sampling_rate`` (Hz).

Frames. BROAD's world is z-up (its files call it ENU) and its IMU frame is the sensor's own
axes with z out of the top of the housing. polnav works in NED/FRD (docs/conventions.md); both sides
are mapped by ``D = diag(1, -1, -1)``, a proper rotation (180 deg about x):

* ``R_nb = D @ R_wi @ D``; as quaternions ``q_nb = [w, x, -y, -z]`` of ``q_wi``;
* IMU vectors ``v_frd = D @ v_imu``.

So the world "north" axis of a BROAD trial is BROAD's world x axis (its files say east): the
headings of a trial are consistent with its ground truth, not geographic. At rest the
accelerometer then reads ``R_nb @ acc_frd ~ [0, 0, -g]`` (checked by ``tests/test_broad.py`` on
the real files).

Where the trials are: a directory given by the caller (``--broad-dir``) or the environment
variable ``POLNAV_BROAD_DIR`` (:func:`broad_dir`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError
from polnav.geometry import unit

__all__ = ["BROAD_DIR_ENV", "BROAD_KEYS", "D_BROAD_TO_NED", "BroadTrial", "broad_dir", "broad_quat_to_ned",
           "broad_vec_to_frd", "find_broad_trials", "load_broad_trial", "ned_quat_to_broad"]

#: The environment variable naming the directory of the BROAD trials.
BROAD_DIR_ENV = "POLNAV_BROAD_DIR"

#: The keys every BROAD trial file holds (``opt_pos`` and ``info`` are optional here).
BROAD_KEYS = ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate")

#: ``diag(1, -1, -1)``: BROAD's z-up world -> NED and BROAD's IMU frame -> FRD.
D_BROAD_TO_NED = np.diag([1.0, -1.0, -1.0])

#: ``D`` on vectors (it is diagonal) and on quaternions (``[w, x, -y, -z]``: ``D R D`` for ``D`` a
#: rotation by 180 deg about x negates the y and z parts).
_V_SIGNS = np.diag(D_BROAD_TO_NED)
_Q_SIGNS = np.concatenate([[1.0], _V_SIGNS])


def broad_dir(directory: str | Path | None = None) -> Path:
    """The BROAD directory: ``directory`` if given, else ``$POLNAV_BROAD_DIR``. Raises
    :class:`PolnavError` when neither is set."""
    if directory is None:
        directory = os.environ.get(BROAD_DIR_ENV) or None
    if directory is None:
        raise PolnavError(f"where are the BROAD trials? pass --broad-dir DIR or set {BROAD_DIR_ENV}")
    return Path(directory)


def find_broad_trials(directory: str | Path | None = None) -> list[Path]:
    """The BROAD trial files (``*.mat``, sorted) in :func:`broad_dir` ``(directory)``; empty if
    there are none or the folder does not exist."""
    d = broad_dir(directory)
    return sorted(d.glob("*.mat")) if d.is_dir() else []


def broad_quat_to_ned(q_wi: NDArray) -> NDArray[np.float64]:
    """BROAD orientation quaternions ``(..., 4)`` (IMU -> z-up world, scalar-first) to ``q_nb``
    (FRD -> NED, scalar-first): ``R_nb = D R_wi D``, i.e. ``[w, x, -y, -z]``. NaN stays NaN."""
    return np.asarray(q_wi, dtype=np.float64) * _Q_SIGNS


def ned_quat_to_broad(q_nb: NDArray) -> NDArray[np.float64]:
    """Inverse of :func:`broad_quat_to_ned` (the map is its own inverse)."""
    return broad_quat_to_ned(q_nb)


def broad_vec_to_frd(v_imu: NDArray) -> NDArray[np.float64]:
    """IMU-frame vectors ``(..., 3)`` of a BROAD trial to FRD body: ``D @ v`` = ``[x, -y, -z]``."""
    return np.asarray(v_imu, dtype=np.float64) * _V_SIGNS


@dataclass(frozen=True)
class BroadTrial:
    """One BROAD trial in polnav's frames.

    ``t`` (s, from 0 at the first sample, uniform at ``rate_hz``); ``gyro_rad_s``, ``acc_m_s2``,
    ``mag_ut`` in FRD body, shape ``(n, 3)``; ``q_nb_truth`` ``(n, 4)`` FRD -> NED scalar-first
    (normalised; NaN rows where the optical system lost track); ``q_truth_broad`` the original
    ``opt_quat`` as stored (IMU -> z-up world); ``movement`` the boolean mask of the samples BROAD's metrics use.
    ``gyro_imu``, ``acc_imu``, ``mag_imu`` keep the raw IMU-frame data (for baselines that run in
    BROAD's own frame).
    """

    name: str
    rate_hz: float
    t: NDArray[np.float64]
    gyro_rad_s: NDArray[np.float64]
    acc_m_s2: NDArray[np.float64]
    mag_ut: NDArray[np.float64]
    q_nb_truth: NDArray[np.float64]
    q_truth_broad: NDArray[np.float64]
    movement: NDArray[np.bool_]
    gyro_imu: NDArray[np.float64]
    acc_imu: NDArray[np.float64]
    mag_imu: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def truth_valid(self) -> NDArray[np.bool_]:
        """Samples with a finite ground-truth quaternion."""
        return np.all(np.isfinite(self.q_nb_truth), axis=1)

    def slice(self, start: int, stop: int) -> BroadTrial:
        """Samples ``start:stop`` (time restarted at 0), e.g. for a short smoke test."""
        s = np.s_[start:stop]
        t = self.t[s]
        if t.size < 2:
            raise PolnavError(f"{self.name}: slice {start}:{stop} holds fewer than 2 samples")
        return BroadTrial(self.name, self.rate_hz, t - t[0], self.gyro_rad_s[s], self.acc_m_s2[s],
                          self.mag_ut[s], self.q_nb_truth[s], self.q_truth_broad[s], self.movement[s],
                          self.gyro_imu[s], self.acc_imu[s], self.mag_imu[s])


def _array(data: dict, key: str, path: Path, cols: int | None) -> NDArray[np.float64]:
    try:
        a = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise PolnavError(f"{path}: BROAD field {key!r} is not numeric ({e})") from None
    if cols is None:
        if a.ndim != 1:
            raise PolnavError(f"{path}: BROAD field {key!r} must be 1-D, got shape {a.shape}")
    elif a.ndim != 2 or a.shape[1] != cols:
        raise PolnavError(f"{path}: BROAD field {key!r} must have shape (n, {cols}), got {a.shape}")
    return a


def load_broad_trial(path: str | Path) -> BroadTrial:
    """Load one BROAD trial (``.mat``) and map it to NED/FRD (see the module docstring).

    Raises :class:`PolnavError` for a missing or unreadable file, a file without the BROAD keys,
    arrays of the wrong shape or of mismatched lengths (a truncated file), a bad sampling rate or
    non-finite IMU samples.
    """
    p = Path(path)
    if not p.is_file():
        raise PolnavError(f"{p}: no such BROAD trial file")
    try:
        import scipy.io

        data = scipy.io.loadmat(str(p), squeeze_me=True)
    except Exception as e:  # noqa: BLE001 - scipy raises many types for a corrupt or truncated file
        raise PolnavError(f"{p}: not a readable MATLAB file ({type(e).__name__}: {e})") from None
    missing = [k for k in BROAD_KEYS if k not in data]
    if missing:
        raise PolnavError(f"{p}: not a BROAD trial, missing {', '.join(missing)}")
    gyr = _array(data, "imu_gyr", p, 3)
    acc = _array(data, "imu_acc", p, 3)
    mag = _array(data, "imu_mag", p, 3)
    quat = _array(data, "opt_quat", p, 4)
    movement = _array(data, "movement", p, None)
    lengths = {"imu_gyr": len(gyr), "imu_acc": len(acc), "imu_mag": len(mag), "opt_quat": len(quat),
               "movement": len(movement)}
    if len(set(lengths.values())) != 1:
        raise PolnavError(f"{p}: BROAD arrays differ in length (truncated?): "
                          + ", ".join(f"{k} {v}" for k, v in lengths.items()))
    n = len(gyr)
    if n < 2:
        raise PolnavError(f"{p}: BROAD trial holds {n} samples")
    try:
        rate = float(np.asarray(data["sampling_rate"]).item())
    except (TypeError, ValueError):
        raise PolnavError(f"{p}: BROAD sampling_rate is not one number") from None
    if not np.isfinite(rate) or rate <= 0:
        raise PolnavError(f"{p}: BROAD sampling_rate must be positive, got {rate}")
    for key, a in (("imu_gyr", gyr), ("imu_acc", acc)):
        if not np.all(np.isfinite(a)):
            raise PolnavError(f"{p}: BROAD {key} has {int(np.sum(~np.isfinite(a).all(1)))} non-finite samples")
    if not np.all(np.isin(movement, (0.0, 1.0))):
        raise PolnavError(f"{p}: BROAD movement must be a 0/1 mask")
    # q_nb_truth is normalised (the file stores it at float precision); NaN rows stay NaN
    q_unit = unit(quat)
    return BroadTrial(
        name=p.stem, rate_hz=rate, t=np.arange(n) / rate,
        gyro_rad_s=broad_vec_to_frd(gyr), acc_m_s2=broad_vec_to_frd(acc), mag_ut=broad_vec_to_frd(mag),
        q_nb_truth=broad_quat_to_ned(q_unit), q_truth_broad=quat, movement=movement.astype(bool),
        gyro_imu=np.ascontiguousarray(gyr), acc_imu=np.ascontiguousarray(acc), mag_imu=np.ascontiguousarray(mag))
