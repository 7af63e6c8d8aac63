"""Jobs over a process pool with a tqdm progress bar (the benchmarks' Monte Carlo runs).

Ctrl-C or SIGTERM stops the run within a second or two: the workers ignore SIGINT, and the parent
terminates them, says how many jobs were finished and exits with status 130."""

from __future__ import annotations

import multiprocessing
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from tqdm import tqdm

__all__ = ["map_jobs"]


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides, and terminates the pool
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def map_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int, what: str) -> list[Any]:
    """``fn`` over ``jobs`` in ``workers`` processes (in this process if 1), in order, with a
    progress bar on stderr labelled ``what``."""
    out: list[Any] = []
    previous = signal.signal(signal.SIGTERM, _interrupt)
    pool = None
    try:
        if workers <= 1 or len(jobs) == 1:
            results = map(fn, jobs)
        else:
            pool = multiprocessing.Pool(workers, initializer=_worker_init)
            results = pool.imap(fn, jobs)
        for r in tqdm(results, total=len(jobs), desc=what, leave=False):
            out.append(r)
        return out
    except KeyboardInterrupt:
        print(f"{what}: interrupted after {len(out)} of {len(jobs)} jobs", file=sys.stderr, flush=True)
        raise SystemExit(130) from None
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
        signal.signal(signal.SIGTERM, previous)
