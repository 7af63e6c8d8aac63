"""Many logs at once: :func:`replay_logs` replays a list of logs in this process, in ``jobs``
worker processes, or on a Dask distributed cluster (``dask_address``; the ``fleet`` extra),
and yields each result as it is ready."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

from polnav.errors import PolnavError
from polnav.progress import progress
from polnav.replay.result import ReplayResult
from polnav.replay.run import ReplayOptions, replay_path

__all__ = ["DASK_CONNECT_TIMEOUT_S", "replay_logs"]

#: How long to try reaching a Dask scheduler (s).
DASK_CONNECT_TIMEOUT_S = 10.0


def replay_logs(paths: Sequence[str | Path], options: ReplayOptions = ReplayOptions(), *, jobs: int = 1,
                dask_address: str | None = None) -> Iterator[ReplayResult]:
    """Replay every log of ``paths`` (:func:`~polnav.replay.run.replay_path`), yielding results
    as they finish (in order with one job), with a progress bar over the logs."""
    paths = [str(p) for p in paths]
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise PolnavError(f"jobs must be a whole number >= 1, got {jobs!r}")
    bar = progress(total=len(paths), desc="replay", unit="log", leave=False)
    try:
        if dask_address is not None:
            yield from _counted(_on_dask(paths, options, dask_address), bar)
        elif jobs == 1 or len(paths) == 1:
            yield from _counted((replay_path(p, options) for p in paths), bar)
        else:
            quiet = replace(options, show_progress=False)  # one bar, the parent's
            with ProcessPoolExecutor(max_workers=min(jobs, len(paths))) as pool:
                futures = [pool.submit(replay_path, p, quiet) for p in paths]
                try:
                    yield from _counted((f.result() for f in as_completed(futures)), bar)
                finally:
                    for f in futures:
                        f.cancel()
    finally:
        bar.close()


def _counted(results: Iterator[ReplayResult], bar) -> Iterator[ReplayResult]:
    for r in results:
        bar.update(1)
        yield r


def _on_dask(paths: list[str], options: ReplayOptions, address: str) -> Iterator[ReplayResult]:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise PolnavError("--dask needs Dask's distributed scheduler: pip install 'polnav[fleet]'") from None
    try:
        client = Client(address, timeout=f"{DASK_CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError, ValueError) as e:
        raise PolnavError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    try:
        quiet = replace(options, show_progress=False)
        futures = client.map(replay_path, paths, options=quiet, pure=False)
        for f in dask_completed(futures):
            yield f.result()
    finally:
        client.close()
