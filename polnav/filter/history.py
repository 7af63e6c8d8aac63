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

import numpy as np

from polnav.filter.backend import sensitivity_of
from polnav.filter.quaternion import euler_zyx_s

__all__ = ["FilterHistory"]

_NAN3 = [float("nan")] * 3


class FilterHistory:
    """Rows appended by :class:`polnav.filter.AttitudeFilter`; read them with :meth:`to_arrays`
    or the attributes of the same names (arrays, built on first access after a change).

    The state rows are kept as chunks ``(t (m,), x (m, 19), P (m, n, n))``, ``x = [q, b, c,
    roll, pitch, yaw]`` (rad; ``c`` the gyro correction ``C``), the layout the compiled
    propagation records (:mod:`polnav.filter.propagation`); single rows gather in lists until
    a chunk or the export."""

    STATE_KEYS = ("t", "q_nb", "euler_deg", "gyro_bias", "gyro_sensitivity", "P")
    INNOV_KEYS = ("innov_t", "innov_kind", "innov", "innov_var", "nis", "test_ratio", "accepted")

    def __init__(self) -> None:
        self._chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._t: list[float] = []
        self._x: list[tuple] = []
        self._P: list[np.ndarray] = []
        self._n = 0
        self._rows: dict[str, list] = {k: [] for k in self.INNOV_KEYS}
        self._cache: dict[str, np.ndarray] | None = None
        #: the filter's health counters at the end of the run (set by :meth:`polnav.pipeline.Pipeline.run`)
        self.health: dict = {}

    def __len__(self) -> int:
        return self._n

    def record_state(self, t: float, q, b, P, c=(0.0,) * 9) -> None:
        """A state row; ``c``: the gyro correction ``C`` (row-major 9-tuple)."""
        self._t.append(t)
        self._x.append((*q, *tuple(b), *c, *euler_zyx_s(q)))
        self._P.append(np.array(P, copy=True))
        self._n += 1
        self._cache = None

    def record_states(self, t: np.ndarray, x: np.ndarray, P: np.ndarray) -> None:
        """State rows as the compiled propagation records them: times ``t`` (m,), ``x`` (m, 19)
        and ``P`` (m, n, n) (kept, not copied)."""
        self._flush()
        self._chunks.append((t, x, P))
        self._n += t.size
        self._cache = None

    def _flush(self) -> None:
        """The single rows as a chunk."""
        if self._t:
            self._chunks.append((np.array(self._t), np.array(self._x), np.array(self._P)))
            self._t, self._x, self._P = [], [], []

    def record_innovation(self, t: float, kind: str, y: list[float], var: list[float], nis: float, test_ratio: float,
                          accepted: bool) -> None:
        """An innovation row: the residual ``y`` and the diagonal ``var`` of its covariance ``S``
        (lists of 1 to 3 floats)."""
        r = self._rows
        pad = _NAN3[: 3 - len(y)]
        r["innov_t"].append(t)
        r["innov_kind"].append(kind)
        r["innov"].append(y + pad)
        r["innov_var"].append(var + pad)
        r["nis"].append(nis)
        r["test_ratio"].append(test_ratio)
        r["accepted"].append(bool(accepted))
        self._cache = None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """All columns as numpy arrays (``innov_kind`` as a string array)."""
        if self._cache is None:
            self._flush()
            if self._chunks:
                t, x, P = (np.concatenate(c) for c in zip(*self._chunks))
                self._chunks = [(t, x, P)]
                out = {"t": t, "q_nb": x[:, :4], "euler_deg": np.degrees(x[:, 16:]), "gyro_bias": x[:, 4:7],
                       "gyro_sensitivity": sensitivity_of(x[:, 7:16]), "P": P}
            else:
                out = {"t": np.zeros(0), "q_nb": np.zeros((0, 4)), "euler_deg": np.zeros((0, 3)),
                       "gyro_bias": np.zeros((0, 3)), "gyro_sensitivity": np.zeros((0, 3, 3)), "P": np.zeros((0, 6, 6))}
            r = self._rows
            for k, v in r.items():
                if k == "innov_kind":
                    out[k] = np.array(v, dtype=str)
                elif k == "accepted":
                    out[k] = np.array(v, dtype=bool)
                elif v:
                    out[k] = np.array(v, dtype=np.float64)
                else:
                    out[k] = np.zeros((0, 3) if k in ("innov", "innov_var") else (0,))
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
