"""The Dask side of the studies: a local cluster on 127.0.0.1 or a running scheduler
(:func:`study_client`), the workers' setup (:func:`study_worker_plugin`), maps over the workers
whose results come in order and whose tasks are cancelled on Ctrl-C or an error
(:func:`cluster_map`, :func:`results_in_order`), and Dask's progress bar on stderr.
``distributed`` is imported when first used.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from typing import Any, Callable, Iterable, Iterator

log = logging.getLogger(__name__)


def progress_bar(client, futures):
    """Dask's text progress bar of ``futures``, on stderr (stdout holds --json), in a thread."""
    import threading

    from distributed.diagnostics.progressbar import TextProgressBar

    class StderrBar(TextProgressBar):
        def _draw_bar(self, remaining, all, **kwargs):
            with contextlib.redirect_stdout(sys.stderr):
                super()._draw_bar(remaining, all, **kwargs)

        def _draw_stop(self, **kwargs):
            with contextlib.redirect_stdout(sys.stderr):
                super()._draw_stop(**kwargs)
            sys.stderr.write("\n")

    thread = threading.Thread(
        target=StderrBar,
        args=(futures,),
        kwargs={"scheduler": client.scheduler.address, "interval": "500ms"},
    )
    thread.daemon = True
    thread.start()
    return thread


#: A study worker's event-loop callbacks slowed down (ms): the 20 ms tick and the 0.5 s system
#: monitor wake the event loop thread, whose GIL hand-overs slow the point's own thread (two
#: workers, profiler off, 1.45-1.51x the serial loop with them, 1.58-1.64x with both slowed:
#: bench/study_scaling.py --points 24).
WORKER_CALLBACK_MS = {"tick": 1000, "monitor": 5000}


#: The nanny's environment for new worker processes without distributed's default
#: MALLOC_TRIM_THRESHOLD_=65536 (glibc then gives freed heap back after every large temporary
#: and faults it in again: a point 20 % slower, 0.267 s against 0.222 s in one process with
#: that variable set; a worker 0.282 s with it, 0.245 s without). None unsets a variable
#: (distributed.nanny._get_env_variables); a study worker's peak memory without it is 124 MB.
WORKER_MALLOC_ENVIRON = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


#: Below this trim threshold (bytes) a worker warns that its points run slower.
_SLOW_TRIM_THRESHOLD = 1 << 20


def study_worker_plugin():
    """A worker plugin, also on workers that join a running cluster: one BLAS thread per worker
    process (``layout.one_blas_thread``), no statistical profiler (its stack sampling every
    10 ms made a point 25-30 % slower inside a worker: 1.28x against 1.51x on two workers), the
    point's modules imported (:func:`.point.warm_up`) and the event loop's housekeeping less
    often (:data:`WORKER_CALLBACK_MS`); it warns on a worker started with a small glibc trim
    threshold (:data:`WORKER_MALLOC_ENVIRON`). Built here: distributed is imported when used."""
    from distributed import WorkerPlugin

    class StudyWorker(WorkerPlugin):
        idempotent = True
        name = "tail-buffet-study-worker"

        def setup(self, worker) -> None:
            from ..control_design.layout import one_blas_thread
            from .point import warm_up

            one_blas_thread()
            warm_up()
            trim = os.environ.get("MALLOC_TRIM_THRESHOLD_", "")
            if trim.isdigit() and int(trim) < _SLOW_TRIM_THRESHOLD:
                log.warning(
                    "study worker %s: MALLOC_TRIM_THRESHOLD_=%s makes each point about 20 %% "
                    "slower; start `dask worker` with MALLOC_TRIM_THRESHOLD_=%d in its "
                    "environment",
                    worker.address,
                    trim,
                    128 << 20,
                )
            for name in ("profile", "profile-cycle"):
                callback = worker.periodic_callbacks.pop(name, None)
                if callback is not None:
                    callback.stop()
            for name, ms in WORKER_CALLBACK_MS.items():
                callback = worker.periodic_callbacks.get(name)
                if callback is not None:
                    callback.stop()
                    callback.callback_time = ms
                    callback.start()
            worker._tick_interval = WORKER_CALLBACK_MS["tick"] / 1000  # its own delay check

    return StudyWorker()


def cluster_map(client, name: str = "map") -> Callable[[Callable, Iterable], Iterator]:
    """A ``map`` over ``client``'s workers, results in order as they are needed (the layout
    study's evaluations; tasks ``name-<run>-<i>``); Ctrl-C or an error cancels the ones not
    yet taken."""
    import uuid

    def mapper(fn: Callable, items: Iterable) -> Iterator:
        items = list(items)
        run = uuid.uuid4().hex[:8]
        keys = [f"{name}-{run}-{i}" for i in range(len(items))]
        return results_in_order(client, client.map(fn, items, key=keys))

    return mapper


def results_in_order(client, futures: list) -> Iterator:
    """The futures' results in order as they are needed; Ctrl-C or an error cancels the ones
    not yet taken (on the cluster, not only here)."""
    try:
        for future in futures:
            yield future.result()
    except BaseException:
        client.cancel(futures)
        raise


@contextlib.contextmanager
def study_client(scheduler: str = "local", workers: int = 2) -> Iterator[Any]:
    """A ``distributed.Client``: of a new LocalCluster of ``workers`` single-threaded processes
    on 127.0.0.1 (no dashboard), or of the scheduler at ``tcp://HOST:PORT``; every worker runs
    one BLAS thread and no profiler (:func:`study_worker_plugin`)."""
    import dask
    from distributed import Client, LocalCluster

    # The cluster's own start and stop messages are not the run's progress: warnings only.
    with _distributed_logs(logging.WARNING), dask.config.set(WORKER_MALLOC_ENVIRON):
        if scheduler == "local":
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            cluster, client = None, Client(scheduler, timeout=30)
        try:
            client.register_plugin(study_worker_plugin())
            yield client
        finally:
            # Closing logs each step (LocalCluster restores its level first) and the progress
            # feed's cancellation as an error: the study's results are written by then.
            with _distributed_logs(logging.CRITICAL):
                client.close()
                if cluster is not None:
                    cluster.close()


@contextlib.contextmanager
def _distributed_logs(level: int) -> Iterator[None]:
    """The ``distributed`` loggers at ``level`` inside the block, as they were after it."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"]
    loggers = [logging.getLogger(n) for n in ["distributed", *names]]
    before = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(level)
    try:
        yield
    finally:
        for lg, was in zip(loggers, before):
            lg.setLevel(was)
