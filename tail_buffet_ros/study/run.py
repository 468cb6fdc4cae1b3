"""A design study on Dask (``tail-buffet study``): the points of a spec evaluated on a
``distributed`` cluster, cached one by one, written as they finish.

* Shared inputs are built once on the client: the base config with its GAF reduced frequencies
  fixed (``layout.study_base``, so that every point reuses the same DLM influence matrices),
  its FE model (scattered to the workers: no point solves an FE problem), the DLM influence
  matrices, GAF tables and rational fits (of the retained modes and of the spillover plant's)
  of every Mach number on the grid, which every point of that Mach number shares (into the
  model cache, where the workers load them from; a worker without that cache folder builds
  them once and caches them itself) and, for a ``fixed`` study, the base point's tuned
  controller (scattered).
* Each point is cached (``study-point`` entries of :mod:`..io.cache`) under a hash of the base
  config, the point and the study's options, by the client as it arrives: an interrupted study
  resumes with the missing points only; the rows finished before Ctrl-C are in results.csv.
* Workers are processes with one thread and one BLAS thread each and no statistical profiler
  (:func:`study_worker_plugin`).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from ..config.study import (
    AXES,
    POINT_METRICS as METRICS,
    REDESIGN_METRICS,
    StudySpec,
    study_points,
)
from ..buffet.psd_file import file_digest
from ..config.tail import TailConfig, sections_text
from ..control_design.tuning import Tuned
from ..io import cache
from ..structure.fe_model import FEModel
from .point import evaluate_point

log = logging.getLogger(__name__)

#: Percentiles of the summary and the histograms.
PERCENTILES = (5, 50, 95)
TRAILING_COLUMNS = ("warnings", "error", "seconds")


@dataclass(frozen=True)
class StudyInputs:
    """What every point shares: the base config (GAF frequencies fixed), its FE model and, for
    a ``fixed`` study, the base point's controller."""

    base: TailConfig
    fe: FEModel
    fixed: Tuned | None


@dataclass
class StudyResult:
    """Rows in point order, how many were loaded from the cache and how many computed, the time
    the shared inputs took and the time of the points (s)."""

    rows: list[dict[str, Any]]
    columns: list[str]
    n_cached: int
    n_computed: int
    prepare_seconds: float
    seconds: float


def prepare_inputs(study: StudySpec, config: TailConfig) -> StudyInputs:
    """Build the shared inputs on the client (module docstring)."""
    from ..aero.model import build_aero_model
    from ..control_design.layout import study_base
    from ..controllers import controller_kind
    from ..control_design.tail_design import control_problem, spillover_modes, tuned_controller
    from ..structure.modal import Structure

    base = study_base(config)
    structure = Structure.from_config(base)
    mach = study.axes.mach
    machs = sorted(set(mach.values)) if mach is not None and not mach.random else [base.aero.mach]
    n_big, skipped = spillover_modes(base, controller_kind(base.control.controller).full_state)
    for m in machs:
        # The k grid is fixed and the modes are the base ones (a stiffness scale moves only
        # the frequencies), so every point of this Mach number has these GAF tables and fits.
        cfg = dataclasses.replace(base, aero=dataclasses.replace(base.aero, mach=m))
        for n in (base.modal.n_modes, *((n_big,) if study.spillover and not skipped else ())):
            build_aero_model(cfg, n_modes=n, structure=structure)
    fixed = None
    if study.controller == "fixed":
        fixed = tuned_controller(base, control_problem(base, structure=structure))
    return StudyInputs(base, structure.fe, fixed)


def point_key(inputs: StudyInputs, study: StudySpec, point: dict[str, float]) -> str:
    """The cache key of a point: the whole base config, the point and the options, with the
    lineage of the models and designs it is computed from (``io.cache.KINDS``: a new buffet
    fit made the cached rows stale, and they were reused)."""
    options = {
        "point": point,
        "controller": study.controller,
        "spillover": study.spillover,
        "compare_redesign": study.compare_redesign,
    }
    base = inputs.base
    load = "" if base.buffet.source != "file" else file_digest(base.buffet.file)
    return cache.key("study-point", sections_text(base), load, json.dumps(options, sort_keys=True))


def result_columns(config: TailConfig, study: StudySpec) -> list[str]:
    """``index``, the axes, the metrics, each patch's 3-sigma voltage, warnings, error, time."""
    axes = [n for n in AXES if n in study.axes.given()]
    patches = [f"v3sigma_{p.name}" for p in config.patches]
    compared = REDESIGN_METRICS if study.compare_redesign else ()
    return ["index", *axes, *METRICS, *compared, *patches, *TRAILING_COLUMNS]


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # the exact float, read back bit for bit
    return value


class _ResultsFile:
    """results.csv, a row appended (and flushed) as each point finishes."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path, self.columns = path, columns
        self._handle = path.open("w", newline="")
        self._writer = csv.DictWriter(self._handle, columns, extrasaction="ignore")
        self._writer.writeheader()

    def append(self, row: dict[str, Any]) -> None:
        self._writer.writerow({k: _cell(row.get(k)) for k in self.columns})
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()


def write_results(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> Path:
    """results.csv of ``rows`` (atomically: a finished file replaces the growing one)."""
    tmp = path.with_suffix(".csv.tmp")
    out = _ResultsFile(tmp, columns)
    for row in rows:
        out.append(row)
    out.close()
    tmp.replace(path)
    return path


def _load_point(key: str) -> dict[str, Any] | None:
    arrays = cache.load("study-point", key)
    return None if arrays is None else json.loads(str(arrays["row"]))


def _save_point(key: str, row: dict[str, Any]) -> None:
    if not row.get("error"):  # a failed point is tried again when the study resumes
        cache.save("study-point", key, {"row": np.array(json.dumps(row))})


def run_study(
    study: StudySpec,
    config: TailConfig,
    out_dir: Path,
    client: Any = None,
    resume: bool = True,
    progress: bool = False,
) -> StudyResult:
    """Evaluate every point of ``study`` on ``client`` (a ``distributed.Client``; None: in
    this process, one after the other), writing ``out_dir``/results.csv as points finish.

    ``resume``: points found in the cache are not recomputed. Ctrl-C (KeyboardInterrupt) cancels
    the running points and leaves the finished rows in results.csv.
    """
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    points = study_points(study)
    inputs = prepare_inputs(study, config)
    t_prepared = time.perf_counter()
    keys = [point_key(inputs, study, p) for p in points]
    columns = result_columns(inputs.base, study)
    rows: dict[int, dict[str, Any]] = {}
    if resume:
        for i, key in enumerate(keys):
            row = _load_point(key)
            if row is not None:
                rows[i] = row
    n_cached = len(rows)
    missing = [i for i in range(len(points)) if i not in rows]
    log.info(
        "study: %d points, %d from the cache, %d to compute", len(points), n_cached, len(missing)
    )
    results = _ResultsFile(out_dir / "results.csv", columns)
    for i in sorted(rows):
        results.append({"index": i, **rows[i]})

    def finished(i: int, row: dict[str, Any]) -> None:
        rows[i] = row
        _save_point(keys[i], row)
        results.append({"index": i, **row})

    try:
        if client is None:
            for i in missing:
                row = evaluate_point(
                    inputs.base,
                    inputs.fe,
                    points[i],
                    inputs.fixed,
                    study.spillover,
                    study.compare_redesign,
                )
                finished(i, row)
        elif missing:
            _run_distributed(client, inputs, study, points, keys, missing, finished, progress)
    finally:
        results.close()
        ordered = [{"index": i, **rows[i]} for i in sorted(rows)]
        write_results(out_dir / "results.csv", columns, ordered)
    return StudyResult(
        rows=ordered,
        columns=columns,
        n_cached=n_cached,
        n_computed=len(missing),
        prepare_seconds=t_prepared - t0,
        seconds=time.perf_counter() - t_prepared,
    )


def _run_distributed(client, inputs, study, points, keys, missing, finished, progress) -> None:
    from distributed import as_completed

    base, fe = client.scatter([inputs.base, inputs.fe], broadcast=True)
    fixed = None if inputs.fixed is None else client.scatter(inputs.fixed, broadcast=True)
    futures = {}
    for i in missing:
        future = client.submit(
            evaluate_point,
            base,
            fe,
            points[i],
            fixed,
            study.spillover,
            study.compare_redesign,
            key=f"study-point-{keys[i][:24]}",
            retries=0,
        )
        futures[future] = i
    bar = _progress_bar(client, list(futures)) if progress else None
    try:
        for future in as_completed(futures):
            i = futures[future]
            try:
                row = future.result()
            except Exception as err:  # noqa: BLE001 - a worker lost, not the point's own error
                row = {**points[i], "error": f"{type(err).__name__}: {err}", "warnings": ""}
            finished(i, row)
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        if bar is not None:
            bar.join(timeout=5)


def _progress_bar(client, futures):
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


def heatmap_grid(
    rows: list[dict[str, Any]], x: str, y: str, metric: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x values, y values, grid[y, x]) of ``metric`` averaged over the points at each (x, y)
    (a stability flag: the stable fraction; NaN where no point has a value)."""
    xs = np.unique([r[x] for r in rows])
    ys = np.unique([r[y] for r in rows])
    total = np.zeros((ys.size, xs.size))
    count = np.zeros((ys.size, xs.size))
    for r in rows:
        v = r.get(metric)
        if v is None or not np.isfinite(float(v)):
            continue
        i, j = np.searchsorted(ys, r[y]), np.searchsorted(xs, r[x])
        total[i, j] += float(v)
        count[i, j] += 1
    with np.errstate(invalid="ignore"):
        return xs, ys, total / count


def summarize(study: StudySpec, result: StudyResult) -> dict[str, Any]:
    """summary.json: counts, stability fractions, percentiles of every numeric metric."""
    ok = [r for r in result.rows if not r.get("error")]
    failed = [r for r in result.rows if r.get("error")]

    def fraction(name: str) -> float | None:
        vals = [r[name] for r in ok if r.get(name) is not None]
        return sum(map(bool, vals)) / len(vals) if vals else None

    stats = {}
    numeric = [
        c
        for c in result.columns
        if c in METRICS or c in REDESIGN_METRICS or c.startswith("v3sigma_")
    ]
    for name in numeric:
        values = [r.get(name) for r in ok]
        if any(isinstance(v, bool) for v in values):  # a flag: its fraction above
            continue
        vals = np.array([v for v in values if isinstance(v, (int, float))], dtype=float)
        vals = vals[np.isfinite(vals)]
        if vals.size:
            stats[name] = {
                "n": int(vals.size),
                "mean": float(vals.mean()),
                "min": float(vals.min()),
                "max": float(vals.max()),
                **{f"p{q}": float(np.percentile(vals, q)) for q in PERCENTILES},
            }
    per_s = result.n_computed / result.seconds if result.seconds > 0 else math.nan
    return {
        "controller_mode": study.controller,
        "n_points": len(result.rows),
        "n_failed": len(failed),
        "n_cached": result.n_cached,
        "n_computed": result.n_computed,
        "prepare_seconds": result.prepare_seconds,
        "seconds": result.seconds,
        "n_with_warnings": sum(1 for r in ok if r.get("warnings")),
        "points_per_second": per_s,
        "open_loop_stable_fraction": fraction("open_loop_stable"),
        "closed_loop_stable_fraction": fraction("closed_loop_stable"),
        "spillover_stable_fraction": fraction("spillover_stable"),
        "redesign_closed_loop_stable_fraction": fraction("redesign_closed_loop_stable"),
        "failed": [{"index": r["index"], "error": r["error"]} for r in failed[:20]],
        "metrics": stats,
    }
