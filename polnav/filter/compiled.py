"""The filter's compiled kernels (:mod:`polnav.filter.propagation`), imported on first use:
numba takes as long to import as the rest of the filter."""

from __future__ import annotations

from types import ModuleType

__all__ = ["kernels"]

_KERNELS: ModuleType | None = None


def kernels() -> ModuleType:
    """:mod:`polnav.filter.propagation`, imported on the first call (its per-sample kernels
    loaded then too: :func:`~polnav.filter.propagation.warm_up`)."""
    global _KERNELS
    if _KERNELS is None:
        import polnav.filter.propagation as propagation

        propagation.warm_up()
        _KERNELS = propagation
    return _KERNELS
