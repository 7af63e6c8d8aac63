"""Innovation gating, health counters and the realignment rule (as PX4 EKF2 reports them).

Every update's normalized innovation squared ``nis = y.T S^-1 y`` gives the test ratio
``nis / chi2.ppf(p, dof)``; a ratio above 1 (or a non-finite ``nis``) rejects it. After
``realign_after`` consecutive rejected sun, heading, roll/pitch or magnetometer observations,
the attitude is reset from the latest one once it and the one rejected before it ask for the
same correction (within ``REALIGN_AGREE_DEG``).
"""

from __future__ import annotations

import math

import numpy as np

from polnav.errors import PolnavError
from polnav.filter.config import REALIGN_AGREE_DEG, FilterConfig
from polnav.filter.initializer import quat_from_euler_zyx, triad
from polnav.filter.models import DOWN_NED, EulerModel
from polnav.filter.quaternion import angle_s, conjugate_s, euler_zyx_s, mul_s, normalize_s

__all__ = ["KINDS", "REALIGN_KINDS", "Gating", "gate", "new_health", "realign_target"]

#: the observation kinds, each with ``<kind>_accepted``, ``_rejected``, ``_test_ratio`` counters
KINDS = ("sun", "heading", "roll_pitch", "gravity", "mag")
#: the kinds whose runs of rejections realign the attitude
REALIGN_KINDS = ("sun", "heading", "roll_pitch", "mag")
_KEYS = {k: (f"{k}_test_ratio", f"{k}_accepted", f"{k}_rejected") for k in KINDS}


def gate(nis: float, threshold: float) -> tuple[float, bool]:
    """``(test ratio, accepted)`` of an innovation: ``nis / threshold``, accepted when ``<= 1``
    and ``nis`` is finite (compiled into the EKF's update too)."""
    ratio = nis / threshold
    return ratio, bool(ratio <= 1.0) and math.isfinite(nis)


def new_health() -> dict:
    """The health counters of a filter that has seen nothing."""
    h = dict(initialized=False, init_source="", predicts=0, predict_before_init=0, time_not_increasing=0,
             too_old=0, from_future=0, delayed=0, realignments=0, gravity_skipped=0, gravity_samples=0)
    for k in KINDS:
        h[f"{k}_accepted"] = 0
        h[f"{k}_rejected"] = 0
        h[f"{k}_test_ratio"] = math.nan
    return h


def realign_target(model, q, down_b):
    """The attitude (quaternion tuple) an observation implies, ``None`` when it gives none:
    Euler models keep the angles they do not measure; vector models take TRIAD with ``down_b``
    (body) as the primary direction."""
    if isinstance(model, EulerModel):
        rpy = list(euler_zyx_s(q))
        for i, v in zip(model.which, model.z.tolist()):
            rpy[i] = v
        qn = quat_from_euler_zyx(*rpy)
    else:
        try:
            qn = triad(down_b, DOWN_NED, model.m, model.r)
        except PolnavError:
            return None
    return normalize_s(tuple(float(v) for v in qn))


class Gating:
    """The gate thresholds and, per realigning kind, the run of rejections and the correction
    the last rejected observation asked for."""

    def __init__(self, cfg: FilterConfig) -> None:
        self.thresholds = cfg.gate_thresholds
        self.realign_after = int(cfg.realign_after)
        self.reset()

    def reset(self) -> None:
        self.consecutive = dict.fromkeys(REALIGN_KINDS, 0)
        self.prev: dict[str, tuple] = {}

    @staticmethod
    def count(health: dict, kind: str, ratio: float, accepted: bool) -> None:
        """Count an update of ``kind`` in ``health`` and keep its test ratio."""
        k_ratio, k_acc, k_rej = _KEYS[kind]
        health[k_ratio] = ratio
        health[k_acc if accepted else k_rej] += 1

    def after(self, kind: str, accepted: bool, q, model, down_body) -> tuple | None:
        """Follow the run of rejections of ``kind``; returns the attitude to realign to, or
        ``None``. ``q``: the estimate; ``model``: the observation's; ``down_body()``: down in
        body for a vector observation's TRIAD (called only near the end of a run)."""
        cons = self.consecutive
        if kind not in cons:
            return None
        if accepted:
            if cons[kind]:  # (a run of rejections ends)
                cons[kind] = 0
                self.prev.pop(kind, None)
            return None
        cons[kind] += 1
        n = self.realign_after
        if n <= 0 or cons[kind] < n - 1:
            return None
        qn = realign_target(model, q, None if isinstance(model, EulerModel) else down_body())
        if qn is None:
            return None
        d = mul_s(conjugate_s(q), qn)  # the correction, body frame: q_hat (x) d = qn
        prev = self.prev.get(kind)
        self.prev[kind] = d
        if cons[kind] < n or prev is None:
            return None
        if math.degrees(angle_s(mul_s(conjugate_s(prev), d))) > REALIGN_AGREE_DEG:
            return None
        cons[kind] = 0
        self.prev.pop(kind, None)
        return qn

    @staticmethod
    def reset_attitude_cov(P: np.ndarray, sigma_rad: float) -> np.ndarray:
        """``P`` with the attitude block reset to ``sigma_rad^2 I`` and its cross terms cleared."""
        P = np.array(P, copy=True)
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[0, 0] = P[1, 1] = P[2, 2] = sigma_rad**2
        return P
