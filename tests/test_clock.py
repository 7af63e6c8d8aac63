"""TimeSync on synthetic TIMESYNC exchanges: the offset through jittery round trips, reboots and
clock jumps told apart, answers that are not ours ignored."""

from __future__ import annotations

import numpy as np
import pytest

from polnav.errors import PolnavError
from polnav.mavlink.clock import CLOCK_JUMP, REBOOT, SYNCED, TimeSync

MS = 1_000_000  # ns


def exchange(ts: TimeSync, t_ns: int, offset_ns: int, up_ns: int, down_ns: int) -> str | None:
    """One exchange sent at companion time ``t_ns`` to an autopilot ``offset_ns`` ahead, the
    request taking ``up_ns`` and the answer ``down_ns``."""
    ts1 = ts.request(t_ns)
    tc1 = t_ns + up_ns + offset_ns
    return ts.answer(tc1, ts1, t_ns + up_ns + down_ns)


def test_symmetric_exchange_gives_the_exact_offset():
    ts = TimeSync()
    assert not ts.synced and ts.offset_s is None and ts.to_companion(1.0) is None
    assert exchange(ts, 10 * 10**9, -7 * 10**9, 2 * MS, 2 * MS) == SYNCED
    assert ts.offset_s == pytest.approx(-7.0, abs=1e-12)
    assert ts.rtt_s == pytest.approx(0.004)
    assert ts.to_companion(3.0) == pytest.approx(10.0)
    assert ts.to_autopilot(10.0) == pytest.approx(3.0)


def test_the_least_round_trip_wins_over_jittery_ones():
    rng = np.random.default_rng(0)
    ts = TimeSync(window=16)
    offset = 123_456_789_000
    t = 10**9
    for _ in range(16):
        up, down = (int(x) for x in rng.exponential(20 * MS, 2) + 0.2 * MS)  # asymmetric, heavy tails
        exchange(ts, t, offset, up, down)
        t += 500 * MS
    exchange(ts, t, offset, int(0.25 * MS), int(0.25 * MS))
    assert abs(ts.offset_s - offset * 1e-9) < 0.3e-3  # half the least round trip at most
    assert ts.rtt_s == pytest.approx(0.0005)


def test_a_slow_exchange_is_not_used():
    ts = TimeSync(max_rtt_s=0.1)
    assert exchange(ts, 10**9, 0, 100 * MS, 100 * MS) is None
    assert ts.counts["slow"] == 1 and not ts.synced


def test_answers_to_other_requests_are_counted_not_used():
    ts = TimeSync()
    assert ts.answer(5 * 10**9, 42, 10**9) is None
    assert ts.counts["unmatched"] == 1 and not ts.synced


def test_autopilot_reboot_resets_and_resyncs():
    ts = TimeSync()
    exchange(ts, 100 * 10**9, -50 * 10**9, MS, MS)  # the autopilot up 50 s
    exchange(ts, 101 * 10**9, -50 * 10**9, MS, MS)
    assert exchange(ts, 110 * 10**9, -108 * 10**9, MS, MS) == REBOOT  # back at 2 s
    assert ts.offset_s == pytest.approx(-108.0, abs=1e-6)
    assert ts.counts[REBOOT] == 1


def test_boot_time_going_back_in_a_message_is_a_reboot():
    ts = TimeSync()
    exchange(ts, 10**9, 0, MS, MS)
    assert ts.check_boot_time(50.0) is None
    assert ts.check_boot_time(49.5) is None  # within the tolerance (reordered)
    assert ts.check_boot_time(2.0) == REBOOT
    assert not ts.synced
    assert ts.check_boot_time(2.1) is None


def test_companion_clock_stepping_is_a_jump():
    ts = TimeSync()
    exchange(ts, 100 * 10**9, 5 * 10**9, MS, MS)
    # the companion's clock steps forward by 2 s: the offset steps back by as much
    assert exchange(ts, 103 * 10**9, 3 * 10**9, MS, MS) == CLOCK_JUMP
    assert ts.offset_s == pytest.approx(3.0, abs=1e-6)
    # and back by 10 s: its requests' times go back
    assert exchange(ts, 93 * 10**9, 13 * 10**9, MS, MS) == CLOCK_JUMP
    assert ts.counts[CLOCK_JUMP] == 2


def test_a_request_before_a_step_back_answered_after_it_is_dropped():
    ts = TimeSync()
    exchange(ts, 100 * 10**9, 0, MS, MS)
    ts1 = ts.request(101 * 10**9)
    assert ts.answer(101 * 10**9, ts1, 90 * 10**9) == CLOCK_JUMP  # a negative round trip
    assert not ts.synced


def test_small_offset_wander_is_not_a_jump():
    ts = TimeSync(jump_s=0.05)
    exchange(ts, 10**9, 0, MS, MS)
    assert exchange(ts, 2 * 10**9, 20 * MS, MS, MS) == SYNCED


def test_bad_settings_are_refused():
    with pytest.raises(PolnavError):
        TimeSync(window=0)
