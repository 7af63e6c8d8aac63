"""What the companion tells people: the console's health line once a second, and the status
the ground station gets as STATUSTEXT when it changes.

:class:`Counters` are cumulative; :meth:`Counters.line` reads their change over the last call's
interval as rates. :class:`StatusBoard` holds the current conditions (one text per topic: the fix,
the link, the IMU stream, the compass' quality) and gives back those that changed, to be sent
once each rather than repeated.
"""

from __future__ import annotations

from collections import deque

__all__ = ["COMPASS_QUALITY_WINDOW", "DEGRADED_QUALITY", "Counters", "StatusBoard", "compass_quality"]

#: exposures over which the compass' quality is the share that gave an accepted fix
COMPASS_QUALITY_WINDOW = 10
#: below this quality (percent) the compass is degraded
DEGRADED_QUALITY = 50


def compass_quality(accepted: deque[bool]) -> int:
    """The share (percent, 0..100) of the recent exposures that gave a fix the filter accepted."""
    return round(100 * sum(accepted) / len(accepted)) if accepted else 0


class Counters:
    """The companion's running counts (IMU samples, frames, dropped, fixes, fused, sent...)."""

    FIELDS = ("imu", "frames", "dropped", "fixes", "no_fix", "fused", "sent", "stale")

    def __init__(self) -> None:
        self.values = dict.fromkeys(self.FIELDS, 0)
        self._last = dict(self.values)
        self._t_last: float | None = None
        #: per second over the last line's interval
        self.rates = dict.fromkeys(self.FIELDS, 0.0)

    def add(self, name: str, n: int = 1) -> None:
        self.values[name] += n

    def line(self, now: float, link: str, sync: str, extra: str = "") -> str:
        """One health line: rates since the previous line, the link's and the time sync's state."""
        v = self.values
        dt = None if self._t_last is None else now - self._t_last
        if dt:
            self.rates = {k: (v[k] - self._last[k]) / dt for k in v}
        self._last, self._t_last = dict(v), now
        rate = f"{self.rates['imu']:6.1f} Hz" if dt else "     - Hz"
        return (f"link {link} | sync {sync} | imu {rate} | frames {v['frames']} (dropped {v['dropped']}) | "
                f"fixes {v['fixes']} (none {v['no_fix']}) | fused {v['fused']} | sent {v['sent']}{extra}")


class StatusBoard:
    """The current condition per topic; :meth:`set` returns ``(severity, text)`` when it changed."""

    def __init__(self) -> None:
        self._now: dict[str, str | None] = {}

    def set(self, topic: str, text: str | None, severity: int = 4) -> tuple[int, str] | None:
        """Topic ``topic`` is now ``text`` (None: nothing to say): the STATUSTEXT to send, if new."""
        if self._now.get(topic) == text:
            return None
        self._now[topic] = text
        return None if text is None else (severity, text)

    def current(self) -> dict[str, str]:
        return {k: v for k, v in self._now.items() if v is not None}
