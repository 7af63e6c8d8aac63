"""Simulations, reproductions and the long benchmarks, on top of the polnav package.

Importable from the repository root (``from sims.broad import evaluate_broad``) and runnable as
scripts (``python sims/bench_filter.py``). Data paths are arguments or environment variables
(``--broad-dir``, ``POLNAV_BROAD_DIR``). The figures they print are in docs/benchmarks.md.
"""
