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
    item; 1 in a threaded process (forking one, a node or an executor, is unsafe) and in a
    child process (a pool's worker, or a child of this module: the cores are in use already)."""
    if threading.active_count() > 1 or multiprocessing.parent_process() is not None:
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


class Pending:
    """The result of a call started in a forked child (:func:`forked`)."""

    def __init__(self, fn: Callable[[], object]) -> None:
        self._fn, self._proc, self._recv = fn, None, None
        if process_count(2) < 2:
            return  # called inline by result()
        ctx = multiprocessing.get_context("fork")
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_send_result, args=(fn, send), daemon=True)
        self._proc.start()
        send.close()

    @property
    def in_child(self) -> bool:
        """True when the call runs in a child process (else result() calls it here)."""
        return self._proc is not None

    def result(self) -> object:
        """The call's value (waiting for the child), or its exception raised here."""
        if self._proc is None:
            return self._fn()
        try:
            ok, value = self._recv.recv()
        except EOFError:
            raise RuntimeError(f"the child process of {self._fn!r} ended without a result")
        finally:
            self.close()
        if not ok:
            raise value
        return value

    def close(self) -> None:
        """End the child (if still running) and release it."""
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc.join()
            self._recv.close()


def _send_result(fn: Callable[[], object], send) -> None:
    try:
        out = (True, fn())
    except BaseException as err:  # noqa: BLE001 (raised again in the parent)
        out = (False, err)
    try:
        send.send(out)
    except Exception as err:  # an unpicklable result or exception
        send.send((False, RuntimeError(f"{fn!r}: {out[1]!r} not returned ({err})")))


@contextlib.contextmanager
def forked(fn: Callable[[], object]) -> Iterator[Pending]:
    """``fn()`` started in a forked child process while the block runs; the block gets its
    :class:`Pending` result. ``fn`` may close over anything (only its result is pickled). On one
    core or in a threaded process (forking one is unsafe: :func:`process_count`) ``fn`` runs
    in this process at ``result()``. A child still running when the block ends is ended."""
    pending = Pending(fn)
    try:
        yield pending
    finally:
        pending.close()


@contextlib.contextmanager
def in_background(build: Callable[..., object], *args: object) -> Iterator[None]:
    """``build(*args)`` in a second (forked) process while the block runs, waited for at the
    block's end; its result is dropped: ``build`` is a cached one, and the caller's own call
    after the block loads what it left in the cache (and reports its warnings, which the child
    does not). Nothing runs where :func:`forked` would run it in this process (one core, a
    threaded process) or with the cache off; a failure there is only logged, since the
    caller's call then builds (and raises) itself.
    """
    from .io import cache

    if cache.cache_dir() is None:
        yield
        return
    with forked(lambda: build(*args)) as pending:
        yield
        if not pending.in_child:
            return  # the caller's own call builds it
        try:
            pending.result()
        except Exception as err:  # noqa: BLE001 (the caller's own build reports it)
            log.info("background %s failed (%s); built in the foreground", build.__name__, err)
