"""Keeping only believable samples, and saying what was dropped.

Every stream a reader builds goes through :func:`clean_stream`: samples whose values are not
finite or not physically possible are dropped, then the times are made strictly increasing by
keeping the longest strictly increasing subsequence (a spike or a restart of the clock loses
the fewest samples that way), then small islands of samples cut off by a time jump are dropped.
Each step that drops anything adds one sentence to the notes.
"""

from __future__ import annotations

from bisect import bisect_left

import numpy as np
from numpy.typing import NDArray

from polnav.errors import PolnavError

#: physical limits: MEMS gyros saturate at 2000-4000 deg/s, accelerometers at 16-32 g
GYRO_LIMIT_RAD_S = 70.0
ACCEL_LIMIT_M_S2 = 32 * 9.80665 * 1.5
MAG_LIMIT_UT = 2000.0  # the Earth's field is 25-65 uT; a motor next to the sensor a few hundred


def longest_increasing(t: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Mask of a longest strictly increasing subsequence of ``t`` (O(n log n))."""
    n = t.size
    tails: list[float] = []
    tails_idx: list[int] = []
    prev = np.full(n, -1, dtype=np.int64)
    for i, v in enumerate(t.tolist()):
        k = bisect_left(tails, v)
        if k == len(tails):
            tails.append(v)
            tails_idx.append(i)
        else:
            tails[k] = v
            tails_idx[k] = i
        prev[i] = tails_idx[k - 1] if k > 0 else -1
    keep = np.zeros(n, dtype=bool)
    i = tails_idx[-1] if tails_idx else -1
    while i >= 0:
        keep[i] = True
        i = prev[i]
    return keep


def clean_stream(name: str, t: NDArray, values: dict[str, NDArray], notes: list[str],
                 limits: dict[str, float] | None = None, unit_norm: str | None = None,
                 what: str = "samples") -> NDArray[np.bool_]:
    """Mask of the samples of stream ``name`` to keep (times ``t`` in seconds).

    ``values`` are arrays (N, ...) checked for finiteness; ``limits`` gives for some of them
    the largest believable absolute value; ``unit_norm`` names a quaternion array whose norm
    must be within 1 % of 1. Notes are appended for every drop.
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.size
    keep = np.isfinite(t)
    bad_value = np.zeros(n, dtype=bool)
    for k, v in values.items():
        v = np.asarray(v, dtype=np.float64).reshape(n, -1)
        bad = ~np.all(np.isfinite(v), axis=1)
        lim = (limits or {}).get(k)
        if lim is not None:
            with np.errstate(invalid="ignore"):
                bad |= np.any(np.abs(v) > lim, axis=1)
        if k == unit_norm:
            with np.errstate(invalid="ignore"):
                bad |= np.abs(np.linalg.norm(v, axis=1) - 1.0) > 0.01
        bad_value |= bad
    if np.any(~keep):
        notes.append(f"{name}: dropped {int(np.sum(~keep))} {what} without a usable time")
    if np.any(bad_value & keep):
        notes.append(f"{name}: dropped {int(np.sum(bad_value & keep))} {what} with impossible "
                     f"values (not finite, beyond the sensor's range or not a unit quaternion)")
    keep &= ~bad_value
    idx = np.flatnonzero(keep)
    ti = t[idx]
    if ti.size > 1 and not np.all(np.diff(ti) > 0):
        inc = longest_increasing(ti)
        notes.append(f"{name}: dropped {int(np.sum(~inc))} {what} whose time went backwards "
                     "or repeated")
        keep[idx[~inc]] = False
        idx = idx[inc]
        ti = ti[inc]
    if ti.size > 2:
        dt = np.diff(ti)
        jump = max(1.0, 50.0 * float(np.median(dt)))
        cuts = np.flatnonzero(dt > jump)
        if cuts.size:
            bounds = np.concatenate([[0], cuts + 1, [ti.size]])
            sizes = np.diff(bounds)
            small = (sizes <= max(2, 0.01 * ti.size)) & (sizes < sizes.max())
            dropped = 0
            for j in np.flatnonzero(small):
                keep[idx[bounds[j]:bounds[j + 1]]] = False
                dropped += int(sizes[j])
            if dropped:
                notes.append(f"{name}: dropped {dropped} {what} cut off from the rest by a time "
                             "jump")
            big = dt[cuts]
            kept_gaps = [(ti[c], g) for c, g, j in zip(cuts, big, range(len(cuts)))
                         if not (small[j] or small[j + 1])]
            if kept_gaps:
                tg, g = max(kept_gaps, key=lambda x: x[1])
                notes.append(f"{name}: {len(kept_gaps)} gap(s) in time, the longest "
                             f"{g:.3g} s after t = {tg:.3f} s")
    return keep


def parse_guard(path, what: str):
    """Context manager turning a third-party parser's exception into a PolnavError naming the
    file and what was being read."""
    return _Guard(path, what)


class _Guard:
    def __init__(self, path, what):
        self.path, self.what = path, what

    def __enter__(self):
        return self

    def __exit__(self, etype, exc, tb):
        if exc is None or isinstance(exc, (PolnavError, KeyboardInterrupt, SystemExit,
                                           GeneratorExit)):
            return False
        if isinstance(exc, MemoryError):
            raise PolnavError(f"{self.path}: ran out of memory reading {self.what}; the file is "
                              "corrupted or too large") from exc
        if isinstance(exc, Exception):
            raise PolnavError(f"{self.path}: cannot read {self.what}: "
                              f"{type(exc).__name__}: {exc}") from exc
        return False
