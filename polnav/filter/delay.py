"""Delayed fusion: the events of the last ``max_delay_s`` seconds with the state after each, so
that an observation stamped in the past is fused at its own time and the later events replayed.

An event is ``None`` (a start or reset), ``("gyro", w)`` (a propagation to its time),
``("gyros", ts, ws, at, acc)`` (a run of propagations, to the times ``ts`` with the samples
``ws``, and the inertial-mode accelerometer samples ``acc`` after the samples ``at``),
``("acc", a, V)`` (an inertial-mode accelerometer sample, airspeed ``V`` or ``None``),
``("gacc", a, V, base)`` (a block-mode sample with an airspeed) or ``("obs", kind, model)``.
Each entry is ``(t, event, backend state, latest gyro sample, gravity average, its rotation)``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

__all__ = ["DelayBuffer", "replay", "run_to"]


class DelayBuffer:
    """The entries of the last ``max_delay_s`` seconds (and the one before them)."""

    __slots__ = ("entries", "max_delay_s")

    def __init__(self, max_delay_s: float) -> None:
        self.max_delay_s = float(max_delay_s)
        self.entries: deque = deque()

    def push(self, t: float, ev, state, gyro, gav, gav_rot) -> None:
        evs = self.entries
        evs.append((t, ev, state, gyro, gav, gav_rot))
        horizon = t - self.max_delay_s - 1e-9
        while len(evs) > 1 and evs[1][0] <= horizon:
            evs.popleft()

    def clear(self) -> None:
        self.entries.clear()

    def covers(self, t: float, now: float) -> bool:
        """Whether an observation stamped ``t`` (before ``now``) can still be fused."""
        evs = self.entries
        return not (t < now - self.max_delay_s - 1e-9 or not evs or evs[0][0] > t + 1e-9)

    def rewind(self, t: float) -> tuple[tuple, list]:
        """Remove the entries after ``t``; return the last entry at or before ``t`` (it stays)
        and the removed ones, oldest first."""
        evs = self.entries
        i = len(evs) - 1
        while i > 0 and evs[i][0] > t + 1e-9:
            i -= 1
        later = [evs.pop() for _ in range(len(evs) - 1 - i)][::-1]
        return evs[-1], later


def run_to(later: list, t: float, t0: float, gyro) -> tuple | None:
    """The propagation from a snapshot at ``t0`` (latest gyro sample ``gyro``) to ``t``, the
    events after it ``later`` (from :meth:`DelayBuffer.rewind`), as a run ``(ts, ws, at,
    acc)``: the samples at or before ``t`` (within 1 ns) of the run of propagations that
    ``later`` starts with, with their accelerometer samples (taken off it), then, when ``t`` is
    after them, a step to ``t`` at the rate of the sample that covers it; ``None`` when there
    is nothing to propagate."""
    ts, ws, at, acc = np.zeros(0), np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    if later and later[0][1] is not None and later[0][1][0] == "gyros":
        te, (_, rts, rws, rat, racc), *rest = later[0]
        j = int(np.searchsorted(rts, t + 1e-9, side="right"))  # < rts.size: the run ends after t
        n = int(np.searchsorted(rat, j))
        ts, ws, at, acc = rts[:j], rws[:j], rat[:n], racc[:n]
        later[0] = (te, ("gyros", rts[j:], rws[j:], rat[n:] - j, racc[n:]), *rest)
    if t > (float(ts[-1]) if ts.size else t0) + 1e-9:
        for e in later:  # the rate over (t_previous, t]: the first propagation's
            ev = e[1]
            if ev is not None and ev[0] in ("gyro", "gyros"):
                gyro = ev[1] if ev[0] == "gyro" else ev[2][0]
                break
        ts, ws = np.append(ts, t), np.vstack((ws, gyro))
    return (ts, ws, at, acc) if ts.size else None


def replay(later: list, gyro: Callable, gyros: Callable, acc: Callable, block_gravity: Callable,
           obs: Callable) -> None:
    """Run the events ``later`` again, oldest first: ``gyro(w, t)``, ``gyros(ts, ws, at, acc)``,
    ``acc(a, V)``, ``block_gravity(a, V, base)``, ``obs(kind, model)`` (each records its event
    anew)."""
    for te, ev, *_ in later:
        if ev is None:
            continue
        tag = ev[0]
        if tag == "gyro":
            gyro(ev[1], te)
        elif tag == "gyros":
            gyros(*ev[1:])
        elif tag == "acc":
            acc(ev[1], ev[2])
        elif tag == "gacc":
            block_gravity(ev[1], ev[2], ev[3])
        else:
            obs(ev[1], ev[2])
