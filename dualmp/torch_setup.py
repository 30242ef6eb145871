"""Thread counts of torch and the BLAS/OpenMP pools (numpy's included), set once per process.

Snakemake runs jobs side by side and exports OMP_NUM_THREADS (and the BLAS
variables) as each job's ``threads:``; the CLI's ``--threads`` defaults to
that, so a job uses what it was given and no more.  One thread (the rules'
default) keeps training bit-reproducible.
"""
from __future__ import annotations

import os
import sys

_BLAS_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def default_threads() -> int:
    """$OMP_NUM_THREADS when set to a positive integer (Snakemake sets it per job), else 1."""
    try:
        n = int(os.environ.get("OMP_NUM_THREADS", "1"))
    except ValueError:
        return 1
    return max(n, 1)


def set_threads(n: int | None = None, load_torch: bool = True) -> None:
    """Use ``n`` threads (None: ``default_threads()``) in BLAS/OpenMP, for libraries
    loaded after this call, and in torch.

    ``load_torch=False`` leaves torch alone unless it is imported already, so an
    S2-only step does not pay torch's import (about a second) just to pin it.
    """
    n = default_threads() if n is None else max(int(n), 1)
    for var in _BLAS_VARS:
        os.environ[var] = str(n)
    # numpy's BLAS is loaded already (the CLI imports numpy first): limit its pool at run
    # time.  Run-time S1 is numpy matrix products at batch one; a multi-threaded BLAS on a
    # busy machine makes them ~20x slower, not faster.
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n)
    if not load_torch and "torch" not in sys.modules:
        return
    import torch

    torch.set_num_threads(n)
    try:
        torch.set_num_interop_threads(n)
    except RuntimeError:  # set once per process, or after parallel work started
        pass


def single_thread() -> None:
    """One thread everywhere (the benchmarks: timings comparable across runs)."""
    set_threads(1)
