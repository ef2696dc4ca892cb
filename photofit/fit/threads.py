"""Threads for a fit's independent NumPy work: the second core while one image is fitted.

NumPy releases the GIL in its sorts, partitions, ``take``, ``searchsorted``, ``bincount`` and
ufunc loops, so a few independent pieces of one statistic (a channel's noise bins,
:func:`photofit.fit.noise._equal_count_bins`; a block of the cluster sums,
:func:`photofit.fit.covariance._segment_sums`) run at once in threads where they are large
enough. Each piece is computed alone, by the same operations in the same order, so the results
are the same to the bit for any number of threads (``tests/test_noise.py``). The caller's
thread computes the first piece itself; the pool holds ``threads - 1`` workers, made at the
first use, and a new one after a fork (a forked child has no worker threads).

The number of threads is the cores this process may run on, :func:`set_fit_threads` (the
CLI's ``--jobs``) or the environment's ``PHOTOFIT_FIT_THREADS``; 1 runs everything in the
caller's thread.
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

__all__ = ["fit_threads", "set_fit_threads", "thread_map", "MIN_PARALLEL_ELEMENTS"]

T = TypeVar("T")
R = TypeVar("R")

#: Pieces smaller than this many array elements run in the caller's thread: below it a
#: thread's hand-over (tens of microseconds) costs about what the second core gains.
MIN_PARALLEL_ELEMENTS = 20_000

_chosen: int | None = None
_pool: ThreadPoolExecutor | None = None
_pool_pid = 0
_lock = threading.Lock()
_inside = threading.local()  # set in the pool's workers: a nested map runs there, serially


def _cores() -> int:
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity else (os.cpu_count() or 1)


def fit_threads() -> int:
    """Threads a fit's statistics use (module docstring)."""
    if _chosen is not None:
        return _chosen
    try:
        given = int(os.environ.get("PHOTOFIT_FIT_THREADS", "0"))
    except ValueError:
        given = 0
    return given if given >= 1 else _cores()


def set_fit_threads(threads: int | None) -> None:
    """Use ``threads`` threads (None: the environment's or the cores, module docstring)."""
    global _chosen
    _chosen = None if threads is None else max(1, int(threads))


def _workers(count: int) -> ThreadPoolExecutor:
    global _pool, _pool_pid
    with _lock:
        if _pool is None or _pool_pid != os.getpid() or _pool._max_workers < count:
            _pool = ThreadPoolExecutor(count, thread_name_prefix="photofit-fit")
            _pool_pid = os.getpid()
        return _pool


def thread_map(function: Callable[[T], R], items: Iterable[T], elements: int = 0) -> list[R]:
    """``[function(item) for item in items]``, the items shared among :func:`fit_threads`
    threads when there are two or more of them and ``elements`` (the array elements one piece
    handles) is at least :data:`MIN_PARALLEL_ELEMENTS`. Each thread takes the next item not
    taken yet (the caller's too), so which thread computes an item varies, never its result.
    The results come in the items' order; an exception in one is raised here once every
    thread has stopped."""
    items = list(items)
    threads = min(fit_threads(), len(items))
    if threads <= 1 or elements < MIN_PARALLEL_ELEMENTS or getattr(_inside, "active", False):
        return [function(item) for item in items]
    results: list = [None] * len(items)
    errors: list[BaseException] = []
    taken = itertools.count()  # next() on it is atomic under the GIL

    def drain(worker: bool) -> None:
        if worker:
            _inside.active = True
        try:
            while not errors:
                index = next(taken)
                if index >= len(items):
                    return
                results[index] = function(items[index])
        except BaseException as exc:  # raised in the caller's thread, below
            errors.append(exc)

    futures = [_workers(threads - 1).submit(drain, True) for _ in range(threads - 1)]
    try:
        drain(False)
    finally:
        for future in futures:
            future.result()  # drain catches its errors: this only waits
    if errors:
        raise errors[0]
    return results
