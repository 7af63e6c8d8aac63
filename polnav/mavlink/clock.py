"""The autopilot's boot clock on the companion's monotonic clock, from MAVLink ``TIMESYNC``.

An exchange (MAVLink common.xml ``TIMESYNC``, nanoseconds): the companion sends ``tc1 = 0``,
``ts1 = its now``; the autopilot answers ``tc1 = its boot time``, ``ts1`` echoed (ArduPilot
``GCS_MAVLINK::handle_timesync``, PX4 ``MavlinkTimesync`` / ``timesync.cpp``). With the answer
received at ``t2`` the round trip is ``rtt = t2 - ts1`` and the offset (autopilot minus
companion) at the midpoint ``offset = tc1 - (ts1 + t2) / 2``, exact when both legs take as long.
A slow leg biases the offset by up to half the round trip, so, as the autopilots' own timesync
weighs the fast exchanges, the estimate is the offset of the exchange with the least round trip
among the last :attr:`TimeSync.window` (a few seconds at the link's rate: crystal drift, tens of
ppm, stays well under a millisecond over them).

A jump is told from the sample itself, without trusting the estimate: the autopilot's clock going
back (``tc1`` below the last one by more than a round trip, the most answers can be reordered by)
is a reboot; the companion's going back (``ts1`` likewise, or a negative round trip) or the offset stepping by more than :attr:`TimeSync.jump_s` beyond the round trip is a clock
jump. Either resets the estimator, which starts again from that exchange. Pure: times are given.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from polnav.errors import PolnavError

__all__ = ["REBOOT", "CLOCK_JUMP", "SYNCED", "TimeSync", "TimesyncSample"]

#: what :meth:`TimeSync.answer` and :meth:`TimeSync.check_boot_time` report
SYNCED, REBOOT, CLOCK_JUMP = "synced", "reboot", "clock jump"

_NS = 1e-9


@dataclass(frozen=True)
class TimesyncSample:
    """One exchange: ``offset_ns`` (autopilot minus companion), ``rtt_ns``, ``t_ns`` (companion,
    at the answer) and the autopilot's ``tc1_ns``."""

    offset_ns: float
    rtt_ns: int
    t_ns: int
    tc1_ns: int


class TimeSync:
    """The offset estimator (module docstring). ``window``: exchanges kept; ``max_rtt_s``: a round
    trip longer than this is not used; ``jump_s``: an offset step beyond this (plus the round
    trip) is a clock jump; ``max_pending``: requests remembered for their answers."""

    def __init__(self, *, window: int = 16, max_rtt_s: float = 0.5, jump_s: float = 0.05,
                 max_pending: int = 64) -> None:
        if window < 1 or max_pending < 1 or not max_rtt_s > 0 or not jump_s > 0:
            raise PolnavError("TimeSync needs window >= 1, max_pending >= 1, max_rtt_s > 0 and jump_s > 0")
        self.window, self.max_rtt_s, self.jump_s = int(window), float(max_rtt_s), float(jump_s)
        self._pending: deque[int] = deque(maxlen=int(max_pending))
        self._samples: deque[TimesyncSample] = deque(maxlen=self.window)
        self._last_tc1: int | None = None
        self._last_ts1: int | None = None
        self._last_boot_s: float | None = None
        #: exchanges used, answers not to our requests, round trips too long, resets by cause
        self.counts = {"samples": 0, "unmatched": 0, "slow": 0, REBOOT: 0, CLOCK_JUMP: 0}

    # -- state -------------------------------------------------------------------------------
    @property
    def synced(self) -> bool:
        """At least one exchange since the start or the last reset."""
        return bool(self._samples)

    @property
    def best(self) -> TimesyncSample | None:
        """The exchange of least round trip in the window (the estimate), or None."""
        return min(self._samples, key=lambda s: s.rtt_ns) if self._samples else None

    @property
    def offset_s(self) -> float | None:
        """Autopilot boot time minus companion time (s), or None before a sync."""
        b = self.best
        return None if b is None else b.offset_ns * _NS

    @property
    def rtt_s(self) -> float | None:
        """The round trip of the estimate's exchange (s); half of it bounds its error."""
        b = self.best
        return None if b is None else b.rtt_ns * _NS

    def reset(self) -> None:
        """Forget every exchange and the clocks seen (after a reboot, a jump or a lost link)."""
        self._pending.clear()
        self._samples.clear()
        self._last_tc1 = self._last_ts1 = None
        self._last_boot_s = None

    # -- exchanges ---------------------------------------------------------------------------
    def request(self, now_ns: int) -> int:
        """Remember a request sent at ``now_ns`` (companion clock, ns); returns its ``ts1``."""
        ts1 = int(now_ns)
        self._pending.append(ts1)
        return ts1

    def answer(self, tc1_ns: int, ts1_ns: int, now_ns: int) -> str | None:
        """An answer (``tc1`` the autopilot's time, ``ts1`` our request's echo) received at
        ``now_ns``: :data:`SYNCED` when used, :data:`REBOOT` or :data:`CLOCK_JUMP` when it showed a
        jump (the estimator is reset and restarts from it), None when not used (not our request,
        or too slow)."""
        tc1, ts1, now = int(tc1_ns), int(ts1_ns), int(now_ns)
        if ts1 not in self._pending:
            self.counts["unmatched"] += 1
            return None
        self._pending.remove(ts1)
        rtt = now - ts1
        event = None
        reorder = self.max_rtt_s / _NS  # answers may come out of order by up to a round trip
        if self._last_tc1 is not None and tc1 < self._last_tc1 - reorder:
            event = REBOOT
        elif rtt < 0 or (self._last_ts1 is not None and ts1 < self._last_ts1 - reorder):
            event = CLOCK_JUMP
        if event is None and rtt * _NS > self.max_rtt_s:
            self.counts["slow"] += 1
            return None
        sample = TimesyncSample(tc1 - (ts1 + now) / 2.0, rtt, now, tc1)
        best = self.best
        if event is None and best is not None and \
                abs(sample.offset_ns - best.offset_ns) * _NS > self.jump_s + (rtt + best.rtt_ns) * _NS:
            event = CLOCK_JUMP
        if event is not None:
            self.counts[event] += 1
            self.reset()
            if rtt < 0 or rtt * _NS > self.max_rtt_s:
                return event  # a companion clock that went back: its next exchange syncs again
        self._samples.append(sample)
        self._last_tc1 = tc1 if self._last_tc1 is None else max(tc1, self._last_tc1)
        self._last_ts1 = ts1 if self._last_ts1 is None else max(ts1, self._last_ts1)
        self.counts["samples"] += 1
        return event or SYNCED

    def check_boot_time(self, t_boot_s: float, tolerance_s: float = 1.0) -> str | None:
        """A boot time seen in a message (s): :data:`REBOOT` (and reset) when it went back by
        more than ``tolerance_s`` from the latest one, else None."""
        last = self._last_boot_s
        if last is not None and t_boot_s < last - tolerance_s:
            self.counts[REBOOT] += 1
            self.reset()
            self._last_boot_s = float(t_boot_s)
            return REBOOT
        if last is None or t_boot_s > last:
            self._last_boot_s = float(t_boot_s)
        return None

    # -- mapping -----------------------------------------------------------------------------
    def to_companion(self, t_boot_s: float) -> float | None:
        """An autopilot boot time (s) on the companion clock (s), or None before a sync."""
        off = self.offset_s
        return None if off is None else float(t_boot_s) - off

    def to_autopilot(self, t_companion_s: float) -> float | None:
        """A companion time (s) on the autopilot's boot clock (s), or None before a sync."""
        off = self.offset_s
        return None if off is None else float(t_companion_s) + off
