"""Jobs over a process pool with a tqdm progress bar (the benchmarks' Monte Carlo runs).

Ctrl-C or SIGTERM stops the run within a second or two: the workers ignore SIGINT, and the parent
terminates them, says how many jobs were finished and exits with status 130. A worker that dies
(killed, out of memory) ends the run with that reason instead of a hang."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from tqdm import tqdm

__all__ = ["map_jobs"]


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides, and terminates the pool
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the workers now: ``shutdown`` alone waits for the running jobs (Python 3.14 has
    ``terminate_workers``; before it the processes are only reachable as ``_processes``)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout=2.0)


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
            pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)
            results = pool.map(fn, jobs)
        for r in tqdm(results, total=len(jobs), desc=what, leave=False):
            out.append(r)
        return out
    except KeyboardInterrupt:
        print(f"{what}: interrupted after {len(out)} of {len(jobs)} jobs", file=sys.stderr, flush=True)
        raise SystemExit(130) from None
    except BrokenProcessPool:
        print(f"{what}: a worker process died after {len(out)} of {len(jobs)} jobs (killed, or out of memory)",
              file=sys.stderr, flush=True)
        raise SystemExit(1) from None
    finally:
        if pool is not None:
            _terminate(pool)
        signal.signal(signal.SIGTERM, previous)
