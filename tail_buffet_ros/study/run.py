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
  (:func:`.cluster.study_worker_plugin`).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
from .cluster import progress_bar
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

    @functools.cached_property
    def base_key_parts(self) -> tuple[str, str]:
        """The base config and its measured load (the file's digest, "" for a synthetic one)
        as a point's key takes them: once for all the points, not a config dump and a file
        read per point."""
        b = self.base
        return sections_text(b), "" if b.buffet.source != "file" else file_digest(b.buffet.file)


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
    return cache.key("study-point", *inputs.base_key_parts, json.dumps(options, sort_keys=True))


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
    bar = progress_bar(client, list(futures)) if progress else None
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
