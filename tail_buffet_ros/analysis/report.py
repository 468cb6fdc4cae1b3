"""``tail-buffet report``: one self-contained HTML page of a run for a design review.

It reads what the stages leave in OUT (``OUT/<stage>/summary.json``, written by every command
run with ``--out``, and its plots) and shows, per stage in the paper's order, the key figures
beside their reference or target with a verdict, every plot (PNG embedded; the PSDs and the
latency histogram also as interactive plots where a ``.plot.json`` lies beside them), every
warning in one box at the top, and the provenance. Nothing is fetched: images, styles and
plotly.js are embedded, so the file opens offline and can be mailed.

:data:`STAGES` is the one list of what a stage shows; :func:`headline` is the short summary the
main job prints; :mod:`.report_html` writes the page.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..metrics import REALTIME_TARGETS
from .figure import PLOT_DATA
from .report_figures import Figure, at_least, at_most, lookup, percent, row, shown


@dataclass(frozen=True)
class Stage:
    """A stage of the chain: its folder in OUT, title, the paper's equations, what it shows."""

    folder: str
    title: str
    equations: str
    figures: Callable[[dict], list[Figure]]
    note: str = ""
    #: The main job's one line of it: (summary key of a figure, short label), in order.
    headline: tuple[tuple[str, str], ...] = ()


@dataclass
class StageResult:
    stage: Stage
    summary: dict | None
    figures: list[Figure] = field(default_factory=list)
    images: list[Path] = field(default_factory=list)
    plots: list[tuple[Path, dict]] = field(default_factory=list)


# -- what each stage shows ----------------------------------------------------------------------
def _model(s: dict) -> list[Figure]:
    f = s.get("frequencies_hz") or []
    return [
        row(s, "modes retained", "n_modes", reference="paper: the first 6 (Sec. VI)"),
        row(s, "FE degrees of freedom", "n_dof"),
        row(s, "first bending frequency f1", "frequencies_hz.0", "Hz"),
        Figure("natural frequencies", ", ".join(f"{x:.4g}" for x in f) + " Hz", "paper Fig. 4"),
        row(
            s,
            "f1 with open electrodes",
            "frequencies_open_circuit_hz.0",
            "Hz",
            reference="above f1: the patches' coupling stiffens",
        ),
        row(
            s,
            "static tip deflection at the rating",
            "static_tip_deflection_at_rating_m",
            "mm",
            1e3,
            reference="paper Fig. 5 (+-600 V)",
        ),
        row(s, "patch capacitance (blocked), patch 1", "capacitance_blocked_nF.0", "nF"),
    ]


def _aero(s: dict) -> list[Figure]:
    rfa, agree = s.get("rfa") or {}, s.get("agreement") or {}
    return [
        row(s, "airspeed", "airspeed_m_s", "m/s", reference="paper: 50 m/s, M = 0"),
        row(s, "DLM panels", "n_panels"),
        Figure(
            "reduced frequencies",
            f"{len(s.get('reduced_frequencies') or [])} in "
            f"{shown(lookup(s, 'k_range.0'))} - {shown(lookup(s, 'k_range.1'))}",
            "paper: 20 in [0.001, 1.0]",
        ),
        row(
            s,
            "rational fit error",
            "rfa.rel_error",
            "%",
            100,
            3,
            f"<= {percent(rfa.get('tolerance'))} % (aero.rfa)",
            at_most=rfa.get("tolerance"),
        ),
        row(s, "flutter speed (state space)", "flutter_speed_m_s", "m/s"),
        row(s, "flutter speed (p-k on the DLM table)", "pk_flutter_speed_m_s", "m/s"),
        row(
            s,
            "state space vs p-k",
            "agreement.speed_difference",
            "%",
            100,
            3,
            f"<= {percent(agree.get('tolerance'))} %",
            at_most=agree.get("tolerance"),
        ),
        row(
            s,
            "flutter speed change with all modes",
            "agreement.modes_difference",
            "%",
            100,
            3,
            "<= the same tolerance (modal truncation)",
            at_most=agree.get("tolerance"),
        ),
        row(
            s,
            "open loop stable at the airspeed",
            "open_loop_stable",
            met=s.get("open_loop_stable"),
        ),
    ]


def _buffet(s: dict) -> list[Figure]:
    return [
        row(s, "load source", "source"),
        row(s, "POD modes retained", "retained_modes"),
        row(
            s,
            "energy retained",
            "energy_fraction",
            "%",
            100,
            4,
            f">= {percent(s.get('energy_fraction_target'))} %",
            at_least=s.get("energy_fraction_target"),
        ),
        row(
            s,
            "colorizing filters' PSD error",
            "psd_rel_error",
            "%",
            100,
            3,
            f"<= {percent(s.get('psd_rel_error_tolerance'))} %",
            at_most=s.get("psd_rel_error_tolerance"),
        ),
        row(s, "filters stable", "filters_stable", met=s.get("filters_stable")),
    ]


def _design(s: dict) -> list[Figure]:
    req = s.get("requirements") or {}
    targets = req.get("targets") or {}
    dm = lookup(s, "disk_margins.input_simultaneous") or {}
    one = lookup(s, "disk_margins.input_loop_at_a_time") or {}
    rs = req.get("robust_stability") or []
    worst = max((x["worst_spectral_radius"] for x in rs), default=None)
    return [
        row(s, "controller", "controller"),
        row(s, "rms reduction at A (model)", "reduction_pct", "%", digits=4),
        row(
            s,
            "largest 3-sigma voltage",
            "max_3sigma_voltage",
            "V",
            digits=4,
            reference=f"<= {shown(s.get('voltage_limit'))} V rating",
            met=s.get("meets_voltage_limit"),
        ),
        row(
            s,
            "common-mode gain margin",
            "gain_margin_db",
            "dB",
            digits=3,
            reference=f">= {shown(targets.get('gain_margin_db'))} dB",
            at_least=targets.get("gain_margin_db"),
        ),
        Figure(
            "simultaneous input disk margin",
            f"+-{shown(dm.get('gain_db'), 3)} dB / +-{shown(dm.get('phase_deg'), 3)} deg",
            f">= +-{shown(targets.get('disk_margin_db'))} dB",
            at_least(dm.get("gain_db"), targets.get("disk_margin_db")),
            "disk_margins.input_simultaneous.gain_db",
            dm.get("gain_db"),
        ),
        Figure(
            "loop-at-a-time input disk margin",
            f"+-{shown(one.get('gain_db'), 3)} dB / +-{shown(one.get('phase_deg'), 3)} deg",
            f">= +-{shown(targets.get('loop_gain_margin_db'))} dB / "
            f"{shown(targets.get('loop_phase_margin_deg'))} deg",
            None
            if not one
            else bool(
                one["gain_db"] >= targets.get("loop_gain_margin_db", 0)
                and one["phase_deg"] >= targets.get("loop_phase_margin_deg", 0)
            ),
            "disk_margins.input_loop_at_a_time.gain_db",
            one.get("gain_db"),
        ),
        Figure(
            "worst spectral radius over the uncertainty corners",
            shown(worst, 6),
            f"<= {shown(targets.get('max_spectral_radius'))}",
            at_most(worst, targets.get("max_spectral_radius")),
            "",
            worst,
        ),
        row(s, "delay margin", "delay_margin_s", "ms", 1e3, 3),
        row(s, "requirements met", "requirements.met", met=req.get("met")),
    ]


def _simulate(s: dict) -> list[Figure]:
    return [
        row(s, "rms reduction at A (simulated)", "reduction_pct", "%"),
        row(
            s,
            "rms reduction at A (exact, Lyapunov)",
            "lyapunov_reduction_pct",
            "%",
            reference="the simulation within its sampling error",
        ),
        row(s, "first-mode PSD peak reduction", "first_mode_psd_peak_reduction_pct", "%"),
        row(s, "largest |V| applied", "max_abs_voltage", "V"),
        row(s, "samples at the voltage limit", "saturated_fraction", "%", 100, 3),
        row(s, "sampled loop stable", "sampled_loop_stable", met=s.get("sampled_loop_stable")),
    ]


def _clearance(s: dict) -> list[Figure]:
    return [
        row(s, "cleared", "cleared", met=s.get("cleared")),
        row(s, "verdict", "verdict"),
        row(s, "points of the uncertainty set", "n_points"),
        row(s, "stable", "stable_fraction", "%", 100),
        row(
            s,
            "worst spectral radius",
            "worst_spectral_radius",
            digits=6,
            reference=f"<= {shown(s.get('max_spectral_radius_required'))}",
            at_most=s.get("max_spectral_radius_required"),
        ),
        row(s, "worst point", "worst_point"),
        row(s, "gain margin met", "gain_margin_met_fraction", "% of points", 100),
        row(s, "disk margin met", "disk_margin_met_fraction", "% of points", 100),
        row(s, "over the voltage limit", "over_voltage_limit_fraction", "% of points", 100),
    ]


def _sil(s: dict) -> list[Figure]:
    period_s = 1.0 / s["rate_hz"] if s.get("rate_hz") else None
    return [
        row(s, "mode, rate", "mode", reference=f"{shown(s.get('rate_hz'))} Hz"),
        row(s, "scheduling", "real_time"),
        row(
            s,
            "rms reduction at A (recorded)",
            "reduction_pct",
            "%",
            reference=f"design: {shown(s.get('design_reduction_pct'))} %",
        ),
        row(s, "first-mode PSD peak reduction", "first_mode_psd_peak_reduction_pct", "%"),
        row(s, "largest |V| applied", "max_abs_voltage", "V", reference="<= the rating"),
        *(
            row(s, label, key, "%", 100, 3, f"<= {100 * target:g} %", at_most=target)
            for key, (label, target) in REALTIME_TARGETS.items()
        ),
        row(s, "round trip p50", "latency_p50_s", "ms", 1e3, 3),
        row(
            s,
            "round trip p99",
            "latency_p99_s",
            "ms",
            1e3,
            3,
            f"< one period ({shown(None if period_s is None else 1e3 * period_s)} ms)",
            at_most=period_s,
        ),
        row(s, "round trip max", "latency_max_s", "ms", 1e3, 3),
        row(
            s, "samples answered", "answered_samples", reference=f"of {shown(s.get('n_samples'))}"
        ),
        row(s, "commands lost", "lost_commands", at_most=0),
    ]


#: The stages in the chain's order: what each shows (one place).
STAGES = (
    Stage(
        "model",
        "Structure and piezo patches",
        "Eqs. 1-17",
        _model,
        "FE tail (scikit-fem) with bonded patches, modal truncation. The element and coupling "
        "are checked in the test suite against Leissa's cantilever-plate frequencies and the "
        "piezo bimorph's closed-form deflection.",
        headline=(
            ("n_modes", "modes"),
            ("frequencies_hz.0", "f1"),
            ("static_tip_deflection_at_rating_m", "tip at the rating"),
        ),
    ),
    Stage(
        "aero",
        "Unsteady aerodynamics and aeroelastic model",
        "Eqs. 18-30",
        _aero,
        "Doublet-lattice GAFs (panelaero) and a minimum-state fit; the DLM is checked against "
        "Theodorsen and published flutter cases in the test suite.",
        headline=(
            ("flutter_speed_m_s", "flutter"),
            ("agreement.speed_difference", "p-k apart"),
            ("rfa.rel_error", "fit error"),
        ),
    ),
    Stage(
        "buffet",
        "Buffet loads",
        "Eqs. 31-53",
        _buffet,
        "POD of the cross-spectral matrix and colorizing filters.",
        headline=(
            ("retained_modes", "POD modes"),
            ("energy_fraction", "energy"),
            ("psd_rel_error", "filter error"),
        ),
    ),
    Stage(
        "design",
        "Controller design",
        "Eqs. 54-63",
        _design,
        "The tuned output-feedback controller on the sampled loop, with the margins and the "
        "robust stability a flight system is held to.",
        headline=(
            ("controller", ""),
            ("reduction_pct", "rms"),
            ("max_3sigma_voltage", "3-sigma"),
            ("gain_margin_db", "gain margin"),
            ("disk_margins.input_simultaneous.gain_db", "disk"),
        ),
    ),
    Stage(
        "simulate",
        "Closed-loop simulation",
        "Figs. 8-11",
        _simulate,
        headline=(
            ("reduction_pct", "rms"),
            ("first_mode_psd_peak_reduction_pct", "first-mode peak"),
        ),
    ),
    Stage(
        "clearance",
        "Clearance over the uncertainty set",
        "",
        _clearance,
        "The design on every point of the tail's uncertainty set (local Dask cluster).",
        headline=(
            ("cleared", "cleared"),
            ("n_points", "points"),
            ("worst_spectral_radius", "worst radius"),
        ),
    ),
    Stage(
        "sil",
        "ROS 2 software in the loop",
        "",
        _sil,
        "Plant, controller and recorder as ROS 2 nodes; the figures are the recording's.",
        headline=(
            ("reduction_pct", "rms"),
            ("stale_tick_fraction", "stale ticks"),
            ("deadline_miss_fraction", "deadline misses"),
            ("latency_p99_s", "p99"),
        ),
    ),
)


# -- reading ------------------------------------------------------------------------------------
def read_stages(out: Path) -> list[StageResult]:
    """Each stage's summary, figures, images and interactive-plot data found in ``out``."""
    results = []
    for stage in STAGES:
        folder = out / stage.folder
        path = folder / "summary.json"
        summary = _read_json(path) if path.is_file() else None
        r = StageResult(stage, summary)
        if summary is not None:
            r.figures = stage.figures(summary)
            r.images = sorted(folder.glob("*.png"))
            for p in sorted(folder.glob(f"*{PLOT_DATA}")):
                r.plots.append((p, _read_json(p)))
        results.append(r)
    return results


def _read_json(path: Path) -> dict:
    """A stage's JSON file; a ValueError naming it when it is not one (cut short, edited)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not readable as the stage's JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a JSON object")
    return data


def warnings_of(results: list[StageResult]) -> list[tuple[str, str]]:
    """(stage, warning) of every stage."""
    return [
        (r.stage.folder, w) for r in results if r.summary for w in r.summary.get("warnings") or []
    ]


def headline(out: Path, results: list[StageResult] | None = None) -> list[str]:
    """The main job's short summary: a line per stage (:attr:`Stage.headline`), the warnings."""
    results = read_stages(out) if results is None else results
    lines = []
    for r in results:
        if r.summary is None:
            continue
        by_key = {f.key: f for f in r.figures}
        parts = []
        for key, short in r.stage.headline:
            f = by_key.get(key)
            if f is not None:
                verdict = "" if f.met is None else (" ok" if f.met else " NOT MET")
                parts.append(f"{short} {f.value}{verdict}".strip())
        shown = {key for key, _ in r.stage.headline}
        parts += [f"{f.label} {f.value} NOT MET" for f in r.figures if f.met is False
                  and f.key not in shown]  # a missed target is never left out  # fmt: skip
        lines.append(f"  {r.stage.folder:<10} " + ", ".join(parts))
    warned = warnings_of(results)
    lines.append(f"  {'warnings':<10} {len(warned) or 'none'}")
    lines += [f"    {stage}: {w}" for stage, w in warned]
    return lines
