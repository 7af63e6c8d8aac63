"""Delayed fusion: the events of the last ``max_delay_s`` seconds with the state after each, so
that an observation stamped in the past is fused at its own time and the later events replayed.

An event is ``None`` (a start or reset), ``("gyro", w)`` (a propagation to its time),
``("gyros", ts, ws)`` (a run of propagations, to the times ``ts`` with the samples ``ws``),
``("acc", a, V)`` (an inertial-mode accelerometer sample, airspeed ``V`` or ``None``),
``("gacc", a, V, base)`` (a block-mode sample with an airspeed) or ``("obs", kind, model)``.
Each entry is ``(t, event, backend state, latest gyro sample, gravity average, its rotation)``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

__all__ = ["DelayBuffer", "next_gyro", "replay", "split_run"]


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


def next_gyro(later: list, default):
    """The gyro sample of the first propagation among ``later`` (``default`` if none)."""
    for e in later:
        ev = e[1]
        if ev is not None and ev[0] == "gyro":
            return ev[1]
        if ev is not None and ev[0] == "gyros":
            return ev[2][0]
    return default


def split_run(later: list, t: float):
    """The samples ``(ts, ws)`` at or before ``t`` (within 1 ns) of the run of propagations that
    ``later`` (from :meth:`DelayBuffer.rewind`) starts with, removed from it; ``None`` if none."""
    if not later or later[0][1] is None or later[0][1][0] != "gyros":
        return None
    te, (_, ts, ws), *rest = later[0]
    j = int(np.searchsorted(ts, t + 1e-9, side="right"))  # < ts.size: the run ends after t
    if j == 0:
        return None
    later[0] = (te, ("gyros", ts[j:], ws[j:]), *rest)
    return ts[:j], ws[:j]


def replay(later: list, gyro: Callable, gyros: Callable, acc: Callable, block_gravity: Callable,
           obs: Callable) -> None:
    """Run the events ``later`` again, oldest first: ``gyro(w, t)``, ``gyros(ts, ws)``,
    ``acc(a, V)``, ``block_gravity(a, V, base)``, ``obs(kind, model)`` (each records its event
    anew)."""
    for te, ev, *_ in later:
        if ev is None:
            continue
        tag = ev[0]
        if tag == "gyro":
            gyro(ev[1], te)
        elif tag == "gyros":
            gyros(ev[1], ev[2])
        elif tag == "acc":
            acc(ev[1], ev[2])
        elif tag == "gacc":
            block_gravity(ev[1], ev[2], ev[3])
        else:
            obs(ev[1], ev[2])
