"""One thread per job: Snakemake already runs jobs in parallel."""
from __future__ import annotations

import os


def single_thread() -> None:
    """Pin BLAS/OpenMP and torch to one thread (call before heavy work)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        import torch
    except ImportError:  # torch is a dependency, but S2-only use should not need it loaded
        return
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set once in this process
        pass
