"""Work of one model's build spread over this machine's cores: one array's work split over
processes (the reduced frequencies of a DLM solve), or an independent cached build run in a
second process while the caller goes on (the spillover plant's fit during the tuning). The
computations stay plain functions; the processes are here. Studies over many configs go to
Dask (issue 16).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import multiprocessing
import os
import threading
from typing import Callable, Iterator

import numpy as np

log = logging.getLogger(__name__)


def process_count(n_items: int, workers: int | None = None) -> int:
    """Processes for ``n_items``: ``workers`` (default: the machine's cores), at most one per
    item, and 1 in a threaded process (forking one, a node or an executor, is unsafe)."""
    if threading.active_count() > 1:
        return 1
    return max(1, min(workers or os.cpu_count() or 1, n_items))


def split_map(
    fn: Callable[[np.ndarray], np.ndarray], items: np.ndarray, workers: int
) -> np.ndarray:
    """``fn`` over contiguous chunks of ``items`` in ``workers`` processes, the results joined
    along the first axis (``fn`` picklable: a module function or a partial of one)."""
    if workers <= 1:
        return fn(items)
    chunks = np.array_split(items, workers)
    ctx = multiprocessing.get_context("fork")  # no re-import of __main__, unlike spawn
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        return np.concatenate(list(pool.map(fn, chunks)))


@contextlib.contextmanager
def in_background(build: Callable[..., object], *args: object) -> Iterator[None]:
    """``build(*args)`` in a second (forked) process while the block runs, waited for at the
    block's end; its result is dropped: ``build`` is a cached one, and the caller's own call
    after the block loads what it left in the cache (and reports its warnings, which the child
    does not). Nothing runs in the background on one core, in a threaded process (forking one
    is unsafe; :func:`process_count`) or with the cache off; a failure there is only logged,
    since the caller's call then builds (and raises) itself.
    """
    from .io import cache

    if process_count(2) < 2 or cache.cache_dir() is None:
        yield
        return
    pool = concurrent.futures.ProcessPoolExecutor(
        1, mp_context=multiprocessing.get_context("fork")
    )
    future = pool.submit(build, *args)
    try:
        yield
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)  # the child ends with its build
        raise
    try:
        future.result()
    except Exception as err:  # noqa: BLE001 (the caller's own build reports it)
        log.info("background %s failed (%s); built in the foreground", build.__name__, err)
    finally:
        pool.shutdown()
