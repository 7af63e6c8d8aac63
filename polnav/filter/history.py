"""What the attitude filter did, step by step, for analysis (like filterpy's ``Saver``).

Two tables, each exported to numpy arrays by :meth:`FilterHistory.to_arrays`:

- **states**, one row per recorded propagation step: ``t`` (s), ``q_nb`` (scalar-first, body FRD
  to NED), ``euler_deg`` (roll, pitch, yaw; ZYX), ``gyro_bias`` (rad/s, body),
  ``gyro_sensitivity`` (3x3, :attr:`polnav.filter.AttitudeFilter.gyro_sensitivity`; zero when not
  estimated), ``P`` (15x15 covariance of ``[dtheta, dbias, dC]``, or 6x6 of ``[dtheta, dbias]``,
  right/body-frame attitude error);
- **innovations**, one row per live measurement update (accepted or rejected): ``innov_t``
  (measurement time), ``innov_kind``, ``innov`` (the residual in the model's measurement space,
  padded with NaN to 3: the 2-D tangent-plane residual for vectors, radians for angles),
  ``innov_var`` (diagonal of ``S``, padded), ``nis`` (``y.T S^-1 y``), ``test_ratio`` (``nis``
  over the gate threshold: accepted when ``<= 1``, as PX4 EKF2 reports it) and ``accepted``.

Replays of delayed observations do not rewrite rows already recorded.
"""

from __future__ import annotations

import math

import numpy as np

from polnav.filter.backend import sensitivity_of
from polnav.filter.quaternion import euler_zyx_s

__all__ = ["FilterHistory"]

_NAN3 = (math.nan, math.nan, math.nan)


class FilterHistory:
    """Rows appended by :class:`polnav.filter.AttitudeFilter`; read them with :meth:`to_arrays`
    or the attributes of the same names (arrays, built on first access after a change)."""

    STATE_KEYS = ("t", "q_nb", "euler_deg", "gyro_bias", "gyro_sensitivity", "P")
    INNOV_KEYS = ("innov_t", "innov_kind", "innov", "innov_var", "nis", "test_ratio", "accepted")

    def __init__(self) -> None:
        self._rows: dict[str, list] = {k: [] for k in self.STATE_KEYS + self.INNOV_KEYS}
        self._cache: dict[str, np.ndarray] | None = None
        #: the filter's health counters at the end of the run (set by :meth:`polnav.pipeline.Pipeline.run`)
        self.health: dict = {}

    def __len__(self) -> int:
        return len(self._rows["t"])

    def record_state(self, t: float, q, b, P, c=(0.0,) * 9) -> None:
        """A state row; ``c``: the gyro correction ``C`` (row-major 9-tuple)."""
        r = self._rows
        r["t"].append(t)
        r["q_nb"].append(tuple(q))
        r["euler_deg"].append(tuple(math.degrees(a) for a in euler_zyx_s(q)))
        r["gyro_bias"].append(tuple(b))
        r["gyro_sensitivity"].append(c)
        r["P"].append(np.array(P, copy=True))
        self._cache = None

    def record_innovation(self, t: float, kind: str, y, S, nis: float, test_ratio: float, accepted: bool) -> None:
        r = self._rows
        y = np.asarray(y, dtype=np.float64).ravel()
        S = np.atleast_2d(np.asarray(S, dtype=np.float64))
        pad = np.full(3, np.nan)
        pad[: y.size] = y
        var = np.full(3, np.nan)
        var[: y.size] = np.diag(S)
        r["innov_t"].append(t)
        r["innov_kind"].append(kind)
        r["innov"].append(pad)
        r["innov_var"].append(var)
        r["nis"].append(nis)
        r["test_ratio"].append(test_ratio)
        r["accepted"].append(bool(accepted))
        self._cache = None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """All columns as numpy arrays (``innov_kind`` as a string array)."""
        if self._cache is None:
            r = self._rows
            shapes = {"q_nb": (0, 4), "euler_deg": (0, 3), "gyro_bias": (0, 3), "gyro_sensitivity": (0, 3, 3),
                      "P": (0, 6, 6), "innov": (0, 3), "innov_var": (0, 3)}
            out = {}
            for k, v in r.items():
                if k == "gyro_sensitivity" and v:  # the rows hold C
                    out[k] = sensitivity_of(v)
                elif k == "innov_kind":
                    out[k] = np.array(v, dtype=str)
                elif k == "accepted":
                    out[k] = np.array(v, dtype=bool)
                elif v:
                    out[k] = np.array(v, dtype=np.float64)
                else:
                    out[k] = np.zeros(shapes.get(k, (0,)))
            self._cache = out
        return dict(self._cache)

    def innovations(self, kind: str) -> dict[str, np.ndarray]:
        """The innovation columns restricted to one observation kind."""
        a = self.to_arrays()
        m = a["innov_kind"] == kind
        return {k: a[k][m] for k in self.INNOV_KEYS}

    def __getattr__(self, name: str):
        if name in FilterHistory.STATE_KEYS or name in FilterHistory.INNOV_KEYS:
            return self.to_arrays()[name]
        raise AttributeError(name)
