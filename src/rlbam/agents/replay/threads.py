"""One BLAS and one torch thread per process: tiny matrices only lose from a second one."""

from __future__ import annotations

import os
import sys

_LIMITED: set[tuple[int, int]] = set()
#: The thread-count variables of the BLAS and OpenMP libraries (read when they load).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_threads(n: int = 1) -> None:
    """Run BLAS (numpy's OpenBLAS) and torch with ``n`` threads in this process.

    Tiny matrices gain nothing from a second thread, and lose 15-30x when the other core is
    busy. threadpoolctl tells the loaded BLAS directly (setting ``OPENBLAS_NUM_THREADS`` only
    works before numpy is imported); the ``*_NUM_THREADS`` variables are set (if unset) for
    child processes. torch is only touched when it is
    already imported; this function never imports it.
    """
    for var in THREAD_VARS:
        os.environ.setdefault(var, str(n))  # for child processes
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != n:
        torch.set_num_threads(n)
    key = (os.getpid(), n)
    if key in _LIMITED:
        return
    _LIMITED.add(key)
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    threadpool_limits(limits=n, user_api="blas")  # applies now, for the rest of the process



__all__ = ["THREAD_VARS", "limit_threads"]
