"""Thread limits of a run's process: torch's intra-op threads and the BLAS libraries'."""

from __future__ import annotations

import os


def set_threads(threads: int) -> None:
    """Limit torch (and BLAS) threads of this process.

    Args:
        threads: Threads per run (``executor.threads_per_run``).
    """
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)
    import torch  # a run's process imports torch anyway; the parent CLI need not

    torch.set_num_threads(threads)
