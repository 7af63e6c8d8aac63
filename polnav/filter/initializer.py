"""The filter's start: TRIAD from a primary direction (gravity, or two agreeing roll/pitch
fixes) and a secondary one (sun, magnetometer, or a heading), at the earlier of their times,
the later one turned back by the gyro samples kept before the start."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation

from polnav.errors import PolnavError
from polnav.filter.config import REALIGN_AGREE_DEG, FilterConfig
from polnav.filter.models import DOWN_NED
from polnav.filter.quaternion import conjugate_s, exp_s, mul_s, normalize_s, rotate_inverse_s
from polnav.geometry import wrap_angle

__all__ = ["Initializer", "quat_from_euler_zyx", "triad"]

_PRIMARY = ("gravity", "roll_pitch")
_SECONDARY = ("sun", "mag", "heading")


def triad(b1, r1, b2, r2) -> np.ndarray:
    """``q_nb`` (scalar-first) from two body directions and their NED references by TRIAD; the
    first pair is primary (exact), the second fixes the rotation about it. Raises
    :class:`PolnavError` when the two directions are within about 1 degree of parallel."""
    b1, r1, b2, r2 = (np.asarray(v, dtype=np.float64) / np.linalg.norm(v) for v in (b1, r1, b2, r2))

    def frame(a, c):
        n = np.cross(a, c)
        s = np.linalg.norm(n)
        if s < 0.02:
            raise PolnavError("TRIAD: the two directions are (nearly) parallel, the attitude is undetermined")
        n = n / s
        return np.column_stack([a, n, np.cross(a, n)])

    return Rotation.from_matrix(frame(r1, r2) @ frame(b1, b2).T).as_quat(canonical=True, scalar_first=True)


def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``q_nb`` (scalar-first, ``w >= 0``) of ZYX Euler angles (rad)."""
    return Rotation.from_euler("ZYX", (yaw, pitch, roll)).as_quat(canonical=True, scalar_first=True)


class Initializer:
    """Waits for the observations to start from, keeping the gyro samples meanwhile.

    :meth:`keep_gyro` stores the samples of the last ``max_delay_s + 1`` s; :meth:`offer` takes
    an observation's model and returns ``(q_nb, t0, source)`` once a primary and a secondary
    within 1 s of each other give an attitude. A roll/pitch fix becomes a primary only when the
    one before it, within 1 s, agrees with it to ``REALIGN_AGREE_DEG``."""

    def __init__(self, cfg: FilterConfig) -> None:
        self.max_delay_s = float(cfg.max_delay_s)
        #: the gyro samples ``(t, w)`` before the start, and the latest one's time
        self.pre: deque = deque()
        self.t_pre: float | None = None
        self.pending: dict = {}  # kind -> (t, model)

    def keep_gyro(self, t: float, w: np.ndarray) -> None:
        if self.t_pre is None or t > self.t_pre:
            pre = self.pre
            pre.append((t, w))
            while len(pre) > 1 and pre[1][0] < t - self.max_delay_s - 1.0:
                pre.popleft()
        self.t_pre = t

    def offer(self, kind: str, model, t: float):
        """Store ``model`` (measured at ``t``); ``(q_nb, t0, source)`` when a start is possible."""
        if kind == "roll_pitch":
            prev = self.pending.get("roll_pitch_candidate")
            self.pending["roll_pitch_candidate"] = (t, model)
            if prev is None or abs(t - prev[0]) > 1.0 or np.max(np.abs(wrap_angle(model.z - prev[1].z))) > (
                    math.radians(REALIGN_AGREE_DEG)):
                return None
        self.pending[kind] = (t, model)
        prim = [k for k in _PRIMARY if k in self.pending]
        sec = [k for k in _SECONDARY if k in self.pending]
        if not prim or not sec:
            return None
        tp, mp = self.pending[prim[0]]
        ts, ms = self.pending[sec[0]]
        if abs(tp - ts) > 1.0:
            return None
        if prim[0] == "gravity":
            roll, pitch = None, None
            down_b = mp.m
        else:
            roll, pitch = float(mp.z[0]), float(mp.z[1])
            down_b = rotate_inverse_s(tuple(quat_from_euler_zyx(roll, pitch, 0.0)), DOWN_NED)
        # at the earlier of the two times: the later vector turned back by the gyro in between
        t0 = min(tp, ts)
        sec_b = ms.m if sec[0] != "heading" else None
        if tp > ts:
            down_b = np.array(rotate_inverse_s(conjugate_s(self.turn(ts, tp)), down_b))
            roll = pitch = None  # of the turned down_b
        elif sec_b is not None and ts > tp:
            sec_b = np.array(rotate_inverse_s(conjugate_s(self.turn(tp, ts)), sec_b))
        try:
            if sec[0] == "heading":
                if roll is None:
                    # body down = R_nb.T [0, 0, 1] = [-sin p, sin r cos p, cos r cos p]
                    pitch = math.asin(max(-1.0, min(1.0, -float(down_b[0]))))
                    roll = math.atan2(float(down_b[1]), float(down_b[2]))
                q = quat_from_euler_zyx(roll, pitch, float(ms.z[0]))
            else:
                q = triad(down_b, DOWN_NED, sec_b, ms.r)
        except PolnavError:
            return None
        self.pending.clear()
        return q, t0, f"{prim[0]}+{sec[0]}"

    def turn(self, t_a: float, t_b: float):
        """The body's rotation from ``t_a`` to ``t_b`` (``t_a <= t_b``; ``R(t_b) = R(t_a)
        R(dq)``) from the kept gyro samples (each held over its interval; after the last, its
        rate)."""
        dq = (1.0, 0.0, 0.0, 0.0)
        t_prev = None
        last = None
        for tk, wk in self.pre:
            lo = t_a if t_prev is None else max(t_a, t_prev)
            hi = min(t_b, tk)
            if hi > lo:
                x, y, z = (float(v) * (hi - lo) for v in wk)
                dq = mul_s(dq, exp_s(x, y, z))
            t_prev, last = tk, wk
        if t_prev is not None and t_b > max(t_a, t_prev):
            span = t_b - max(t_a, t_prev)
            x, y, z = (float(v) * span for v in last)
            dq = mul_s(dq, exp_s(x, y, z))
        return normalize_s(dq)
