"""Progress on long work, the one way for the whole project: a tqdm bar on stderr, shown when
stderr is a terminal and silent otherwise (logs and pipes stay clean)."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import TypeVar

from tqdm import tqdm

__all__ = ["progress"]

T = TypeVar("T")


def progress(iterable: Iterable[T] | None = None, *, total: float | None = None, desc: str = "",
             unit: str = "it", leave: bool = False) -> tqdm:
    """A progress bar over ``iterable`` (or a manual one with ``total`` and ``update(n)``), on
    stderr; disabled when stderr is not a terminal."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, leave=leave, file=sys.stderr,
                disable=None, dynamic_ncols=True, mininterval=0.5)
