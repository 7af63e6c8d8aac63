"""The attitude filter's gravity updates (a part of :class:`~polnav.filter.AttitudeFilter`): the
block mode's sample-by-sample fusion, with or without the centripetal compensation, and the
inertial mode's average (:mod:`polnav.filter.gravity` has the noise models)."""

from __future__ import annotations

import math

import numpy as np

from polnav.checks import number
from polnav.errors import PolnavError
from polnav.filter.backend import corrected_rate_s
from polnav.filter.checks import time_s, vec3
from polnav.filter.gravity import block_model, block_sigma, centripetal
from polnav.filter.models import gravity_model

__all__ = ["GravityFusion"]


class GravityFusion:
    """The gravity updates of :class:`~polnav.filter.AttitudeFilter`, which provides the state
    (``config``, ``_be``, ``_grav``, ``_health``, ``_t``, ``_last_gyro``) and the fusion at a
    time (``_at_time``, ``_fuse``, ``_fuse_now``, ``_push_event``)."""

    def update_gravity(self, acc_m_s2, t: float | None = None, sigma_rad: float | None = None,
                       airspeed_m_s: float | None = None) -> bool:
        """Fuse the accelerometer's gravity direction (body specific force, m/s^2) with the
        adaptive noise of :mod:`polnav.filter.gravity` (``sigma_rad``: its base, default
        ``gravity_sigma_rad``; block mode only). Samples far from 1 g are skipped (counted,
        returns False). ``airspeed_m_s``: the speed (m/s, >= 0) along body x for the
        centripetal compensation, with the rate and bias of the sample's own time."""
        a = vec3(acc_m_s2, "acc_m_s2")
        V = None
        if airspeed_m_s is not None:
            V = number(airspeed_m_s, "airspeed_m_s", 0.0)
        cfg = self.config
        if self.gravity_mode == "inertial" and self.initialized and self._t is not None:
            if sigma_rad is not None:
                raise PolnavError("update_gravity: sigma_rad is not used with gravity_mode='inertial'")
            if float(a @ a) == 0:
                self._health["gravity_skipped"] += 1
                return False
            return self._at_time("gravity", t, lambda: self._acc_step(a, V))
        base = cfg.gravity_sigma_rad if sigma_rad is None else number(sigma_rad, "gravity sigma_rad", 0.0, lo_open=True)
        if V is not None:
            if self.initialized:
                return self._at_time("gravity", t, lambda: self._gravity_block_step(a, V, base))
            m = self._block_model(a, V, base)
        else:
            n = float(np.linalg.norm(a))
            g = self._g
            dev = abs(n - g) / g
            # the measured rate (not bias-corrected: a sample's noise must not depend on when a
            # late observation is fused)
            w = self._last_gyro
            rate = math.sqrt(float(w[0]) ** 2 + float(w[1]) ** 2 + float(w[2]) ** 2)
            ok = n != 0 and dev <= cfg.gravity_max_dev_g
            m = gravity_model(a, block_sigma(cfg, base, dev, rate)) if ok else None
        if m is None:
            self._health["gravity_skipped"] += 1
            return False
        tt = self._t if t is None else time_s(t)
        if tt is not None:
            self._last_down = (tt, m.m)
        return self._fuse("gravity", m, t)

    def _block_model(self, a: np.ndarray, V: float, base: float):
        be = self._be
        return block_model(self.config, a, V, base, centripetal(self.config, V, self._last_gyro, be.b, be.c, be.P))

    def _gravity_block_step(self, a: np.ndarray, V: float, base: float) -> bool:
        """Block mode with an airspeed, at the current state: compensate, fuse, and record a
        ``("gacc", a, V, base)`` event, which a replay rebuilds with the replayed rate and bias."""
        m = self._block_model(a, V, base)
        accepted = False
        if m is None:
            if not self._replaying:
                self._health["gravity_skipped"] += 1
        else:
            self._last_down = (self._t, m.m)
            accepted = self._fuse_now("gravity", m, record=False)
        self._push_event(self._t, ("gacc", a, V, base))
        return accepted

    def _acc_step(self, a: np.ndarray, V: float | None = None) -> bool:
        """Inertial mode: add the sample ``a`` (body, now; with an airspeed ``V`` minus the
        centripetal force of now) to the average and fuse the average when due; records an
        ``("acc", a, V)`` event. Returns whether a fusion happened and was accepted."""
        cfg, be, grav = self.config, self._be, self._grav
        ax, ay, az = float(a[0]), float(a[1]), float(a[2])
        if V is None:  # the turn term's speed: the implied one, no compensation
            v_turn, v_comp = cfg.gravity_implied_speed_m_s, 0.0
        else:
            cen, _, _ = centripetal(cfg, V, self._last_gyro, be.b, be.c, be.P)
            ay, az = ay - cen[1], az - cen[2]
            v_turn, v_comp = cfg.gravity_airspeed_sigma_m_s, V
        rate0 = corrected_rate_s(self._last_gyro, be.b, be.c) if grav.state is None else None
        t = self._t
        grav.add((ax, ay, az), t, rate0, v_turn, v_comp)
        if not self._replaying:
            self._health["gravity_samples"] += 1
        accepted = self._fuse_average(t)
        self._push_event(t, ("acc", a, V))
        return accepted

    def _fuse_average(self, t: float) -> bool:
        """Inertial mode: fuse the average's direction if it is due at ``t`` (now; the next
        fusion is then scheduled). Returns whether a fusion happened and was accepted."""
        cfg, be, grav = self.config, self._be, self._grav
        if not grav.due(t):
            return False
        comp = centripetal(cfg, 0.0, self._last_gyro, be.b, be.c, be.P)[2] if grav.state.v_comp > 0 else 0.0
        res = grav.variance(be.P[3:6, 3:6], comp)
        if res is None:
            if not self._replaying:
                self._health["gravity_skipped"] += 1
            return False
        m = gravity_model(grav.state.mean, math.sqrt(res[0]), checked=True)  # (the average is not zero: res)
        self._last_down = (t, m.m)
        return self._fuse_now("gravity", m, record=False)
