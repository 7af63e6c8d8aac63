"""Row chunks on a small thread pool: numpy releases the GIL, so two cores work at once.

``POLNAV_THREADS`` sets the number of workers (default: the usable CPU count).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from polnav.errors import PolnavError

__all__ = ["map_chunks", "threads"]

_pool: ThreadPoolExecutor | None = None
_pool_workers = 0
_pool_lock = threading.Lock()


def _forget_pool() -> None:
    """In a forked child the pool's threads do not exist: start a new pool when needed."""
    global _pool, _pool_workers, _pool_lock
    _pool, _pool_workers, _pool_lock = None, 0, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def threads() -> int:
    """Worker count: ``POLNAV_THREADS`` or the usable CPU count."""
    env = os.environ.get("POLNAV_THREADS", "")
    if env.strip():
        try:
            return max(1, int(env))
        except ValueError:
            raise PolnavError(f"POLNAV_THREADS must be a whole number, got {env!r}") from None
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def map_chunks(fn: Callable[[int, int], None], n: int, size: int) -> None:
    """Call ``fn(i0, i1)`` over ``[0, n)`` in chunks of ``size``, on worker threads if worth it."""
    starts = range(0, n, size)
    workers = threads() if n > size else 1
    if workers == 1:
        for i0 in starts:
            fn(i0, min(i0 + size, n))
        return
    global _pool, _pool_workers
    with _pool_lock:
        if _pool is None or _pool_workers != workers:
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="polnav")
            _pool_workers = workers
        pool = _pool
    for _ in pool.map(lambda i0: fn(i0, min(i0 + size, n)), starts):
        pass
