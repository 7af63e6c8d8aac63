"""What the two filter backends share: the nominal state around which filterpy holds the error.

The nominal attitude ``q`` (scalar-first tuple, body FRD to NED) and gyro bias ``b`` (rad/s);
filterpy's ``kf.x`` is the error ``[dtheta, dbias]`` (zero between steps) and ``kf.P`` its 6x6
covariance, with the right (body-frame) error ``q = q_hat (x) Exp(dtheta)``, ``b = b_hat + dbias``.
"""

from __future__ import annotations

import numpy as np

from polnav.filter.quaternion import exp_s, mul_s, normalize_s

__all__ = ["NominalState"]

#: filterpy's error state between steps (read-only and shared: filterpy replaces ``x`` at every
#: predict and update, never writes it in place)
ZERO_ERROR = np.zeros(6)
ZERO_ERROR.flags.writeable = False


class NominalState:
    """Nominal ``q``, ``b`` and filterpy's ``kf`` (set by the subclass): state snapshots for
    delayed fusion, undo of a gated update, and the error injection after an update."""

    kf: object

    def __init__(self) -> None:
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.b = np.zeros(3)
        self._saved = None

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def reset(self, q, b, P) -> None:
        self.q = normalize_s(tuple(float(v) for v in q))
        self.b = np.array(b, dtype=np.float64)
        self.kf.P = np.array(P, dtype=np.float64)
        self.kf.x = ZERO_ERROR

    # ``b`` and ``kf.P`` are never written in place (filterpy and the backends replace them with
    # new arrays at every predict / update / reset), so a snapshot shares them without copying.
    def get_state(self):
        return (self.q, self.b, self.kf.P)

    def set_state(self, s) -> None:
        self.q, self.b, self.kf.P = s
        self.kf.x = ZERO_ERROR

    def _save(self) -> None:
        """Remember the state before an update (:meth:`restore` undoes it)."""
        self._saved = (self.q, self.b, self.kf.P)

    def restore(self) -> None:
        """Undo the last update."""
        self.q, self.b, P = self._saved
        self.kf.P = P
        self.kf.x = ZERO_ERROR

    def _inject(self) -> None:
        """Move the error ``kf.x`` into the nominal state and reset it to zero."""
        x0, x1, x2, x3, x4, x5 = self.kf.x.tolist()
        if x0 != 0.0 or x1 != 0.0 or x2 != 0.0:
            self.q = normalize_s(mul_s(self.q, exp_s(x0, x1, x2)))
        b0, b1, b2 = self.b.tolist()
        self.b = np.array((b0 + x3, b1 + x4, b2 + x5))
        self.kf.x = ZERO_ERROR
