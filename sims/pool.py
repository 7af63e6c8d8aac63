"""Jobs over a process pool with a tqdm progress bar (the benchmarks' Monte Carlo runs)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from tqdm import tqdm

__all__ = ["map_jobs"]


def map_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int, what: str) -> list[Any]:
    """``fn`` over ``jobs`` in ``workers`` processes (in this process if 1), in order, with a
    progress bar on stderr labelled ``what``."""
    if workers <= 1 or len(jobs) == 1:
        return [fn(j) for j in tqdm(jobs, desc=what, leave=False)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        try:
            return list(tqdm(pool.map(fn, jobs), total=len(jobs), desc=what, leave=False))
        except BaseException:
            pool.shutdown(cancel_futures=True)
            raise
