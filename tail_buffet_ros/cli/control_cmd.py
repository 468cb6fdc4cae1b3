"""``tail-buffet design`` and ``tail-buffet simulate``: controllers and closed-loop simulation."""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path
from typing import Any, TYPE_CHECKING

from ..controllers import CONTROLLERS
from ..config.tail import TailConfig
from .arguments import add_controller, add_export
from ..metrics import reduction_pct, three_sigma
from ..quality import warn

if TYPE_CHECKING:
    import numpy as np
    from ..control_design.controller import Controller
    from ..control_design.tail_design import ControlProblem
    from ..control_design.tuning import Tuned
    from ..simulation.open_closed import LoopComparison

log = logging.getLogger(__name__)


def with_controller(cfg: TailConfig, name: str | None) -> TailConfig:
    """``cfg`` with ``control.controller`` = ``name`` (None: as it is)."""
    if name is None:
        return cfg
    return dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, controller=name))


def _add_controller_argument(parser: argparse.ArgumentParser) -> None:
    add_controller(parser, tuple(CONTROLLERS))


def add_design_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``design``."""
    _add_controller_argument(parser)
    parser.add_argument(
        "--compare-robust",
        action="store_true",
        help="with --out: sweep the robust design methods (reduction against disk margin, "
        "robust_methods.png; about a minute)",
    )
    add_export(parser, "the plant (A, B_u, B_w, C_y, C_A) and the controller", "FILE.npz|FILE.mat")


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``simulate``."""
    _add_controller_argument(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated seconds (default: simulation.duration_s)",
    )
    parser.add_argument(
        "--seed", type=int, default=None, help="noise seed (default: simulation.seed)"
    )


def controller_arrays(ctrl: Controller) -> dict[str, np.ndarray]:
    """K for static controllers (V = -K y), else Ac, Bc, Cc, Dc and the anti-windup input Hc."""
    if ctrl.is_static:
        return {"K": ctrl.K}
    return {"Ac": ctrl.Ac, "Bc": ctrl.Bc, "Cc": ctrl.Cc, "Dc": ctrl.Dc, "Hc": ctrl.Hc}


def export_design(path: Path, cfg: TailConfig, problem: ControlProblem, tuned: Tuned) -> Path:
    """Plant and controller as ``.npz`` or MATLAB ``.mat`` (a discrete-time controller with
    its sample period ``dt``)."""
    import numpy as np

    from ..control_design.tail_design import loop_eigenvalues
    from ..io.export import write_arrays

    p = problem.plant
    arrays = {
        "A": p.A,
        "B_u": p.B_u,
        "B_w": p.B_w,
        "C_y": p.C_y,
        "C_A": p.C_A,
        **controller_arrays(tuned.controller),
        "closed_loop_eigenvalues": loop_eigenvalues(cfg, p, tuned.controller),
        "dt": np.atleast_1d(np.nan if tuned.controller.dt is None else tuned.controller.dt),
        "rho": np.atleast_1d(tuned.controller.rho or 0.0),
        "r_scale": np.array([] if tuned.controller.r_scale is None else tuned.controller.r_scale),
        "controller": np.array(tuned.controller.name),
        "full_state": np.array(tuned.controller.full_state),
    }
    return write_arrays(path, arrays)


def design_summary(cfg: TailConfig, problem: ControlProblem, tuned: Tuned) -> dict[str, Any]:
    """Reduction, voltages, stability and delay margin of one tuned design: the statistics of
    the sampled loop it was judged on, the continuous loop's beside them."""
    import numpy as np

    from ..control_design.tail_design import loop_eigenvalues, loop_margins
    from ..control_design.tuning import continuous

    limit, s = cfg.control.voltage_limit, cfg.simulation
    lam = loop_eigenvalues(cfg, problem.plant, tuned.controller)
    osc = lam[lam.imag > 0]
    least = osc[np.argsort(-osc.real / np.abs(osc))][:8]  # smallest damping ratios first
    # A discrete-time design has no continuous loop to compare with.
    cont = continuous(problem.plant, tuned.controller) if tuned.controller.dt is None else None
    return {
        "controller": tuned.controller.name,
        "rho": tuned.controller.rho,
        "judged_on": (
            f"sampled loop at {s.rate_hz:g} Hz, {s.delay_samples} sample(s) of delay, sensor "
            f"noise {cfg.control.sensor_noise:g} (m/s)^2 s"
        ),
        "lyapunov_rms_open": tuned.rms_open,
        "lyapunov_rms_closed": tuned.stats.rms_A,
        "reduction_pct": 100 * tuned.reduction,
        "continuous_reduction_pct": (
            reduction_pct(problem.rms_open, cont.rms_A) if cont and cont.stable else None
        ),
        "continuous_max_3sigma_voltage": cont.max_3sigma_V if cont and cont.stable else None,
        "max_3sigma_voltage": tuned.stats.max_3sigma_V,
        "patch_3sigma_voltages": [round(float(three_sigma(v)), 1) for v in tuned.stats.rms_V],
        "r_scale": None if tuned.controller.r_scale is None else tuned.controller.r_scale.tolist(),
        "bound": tuned.bound,
        "shared_weight_reduction_pct": (
            None if tuned.shared_reduction is None else 100 * tuned.shared_reduction
        ),
        "voltage_limit": limit,
        "meets_voltage_limit": bool(tuned.stats.max_3sigma_V <= limit * (1 + 1e-9)),
        **loop_margins(cfg, problem, tuned),
        "n_closed_loop_eigenvalues": int(lam.size),
        "least_damped_eigenvalues": [[float(z.real), float(z.imag)] for z in least],
        "least_damped_frequencies_hz": [float(abs(z.imag)) / (2 * np.pi) for z in least],
        "least_damped_ratios": [float(-z.real / abs(z)) for z in least],
    }


def run_design(args: argparse.Namespace) -> dict[str, Any]:
    """Tune the controller, report it, export it."""
    from ..control_design.tail_design import (
        control_problem,
        requirement_check,
        spillover_check,
        tuned_controller,
    )

    cfg = with_controller(args.tail, args.controller)
    problem = control_problem(cfg)
    tuned = tuned_controller(cfg, problem)  # the spillover fit on the second core meanwhile
    summary = design_summary(cfg, problem, tuned)
    # The sampled loop adds its command delay and, through the hold, half a sample more.
    delay_s = (cfg.simulation.delay_samples + 0.5) / cfg.simulation.rate_hz
    margin = summary["delay_margin_s"]
    if summary["closed_loop_stable"] and margin is not None and margin <= delay_s:
        warn(
            f"control: the {tuned.controller.name} design's delay margin "
            f"{1e3 * summary['delay_margin_s']:.2f} ms is within the sampled loop's own delay "
            f"({1e3 * delay_s:g} ms: simulation.delay_samples and the hold): the loop that runs "
            "is likely unstable; check it with tail-buffet simulate"
        )
    check = requirement_check(cfg, problem)  # its corner and spillover plants built once
    if not tuned.controller.full_state:
        summary["requirements"] = report = check.report(tuned.controller)
        if not report["met"]:
            warn(
                f"control: the {tuned.controller.name} design misses control.requirements: "
                + "; ".join(report["failed"])
            )
    summary["spillover"] = spillover_check(cfg, tuned)
    if args.export is not None:
        summary["export"] = str(export_design(args.export, cfg, problem, tuned))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        summary["artifacts"] = [
            str(tradeoff_plot(args.out, cfg, problem)),
            str(margin_plot(args.out, cfg, problem, tuned)),
        ]
        if args.compare_robust:
            rows, plot = robust_methods_plot(args.out, cfg, problem, check, summary)
            summary["robust_methods"] = rows
            summary["artifacts"].append(str(plot))
    elif args.compare_robust:
        raise ValueError("--compare-robust writes a plot: give --out DIR")
    return summary


def robust_methods_plot(out: Path, cfg: TailConfig, problem: ControlProblem, check, summary):
    """The robust design families (``control_design.robust_methods``) and their plot;
    ``check``: the design's ``requirements.RequirementCheck``."""
    from ..analysis.study_plots import plot_robust_methods
    from ..control_design.robust_methods import compare

    c = cfg.control
    rows = compare(cfg, problem, check)
    req = summary.get("requirements") or {}
    shipped = None
    if req.get("disk_margins"):
        least = [req["disk_margins"]["input_simultaneous"]["gain_db"]]
        if (req.get("spillover_margins") or {}).get("disk_margins"):
            least.append(req["spillover_margins"]["disk_margins"]["input_simultaneous"]["gain_db"])
        shipped = (min(least), summary["reduction_pct"])
    plot = plot_robust_methods(
        out / "robust_methods.png", rows, c.requirements.disk_margin_db, shipped
    )
    return rows, plot


def margin_plot(out: Path, cfg: TailConfig, problem: ControlProblem, tuned: Tuned) -> Path:
    """The input sensitivity and complementary sensitivity of the design's sampled loop over
    frequency, with the simultaneous disk margin and the requirement marked."""
    import numpy as np

    from ..analysis.loop_plots import plot_margins
    from ..control_design.tail_design import design_margins
    from ..control_design.margins import frequency_grid

    margins = design_margins(cfg)
    f = frequency_grid(margins.dt, n=800)
    curves = margins.sensitivity_curves(problem.plant, tuned.controller, f)
    return plot_margins(
        out / "margins.png",
        curves,
        cfg.control.requirements.disk_margin_db,
        np.asarray(problem.plant.freq_hz),
        tuned.controller.name,
    )


def tradeoff_plot(out: Path, cfg: TailConfig, problem: ControlProblem) -> Path:
    """Trade-off curves of every controller (reduction against 3-sigma voltage)."""
    from ..control_design.tail_design import tuned_controller
    from ..analysis.loop_plots import plot_tradeoff

    curves = {
        name: tuned_controller(cfg, problem, name)
        for name, kind in CONTROLLERS.items()
        if kind.weighted
    }
    return plot_tradeoff(
        out / "tradeoff.png",
        {n: t.curve for n, t in curves.items()},
        {n: (100 * t.reduction, t.stats.max_3sigma_V) for n, t in curves.items()},
        cfg.control.voltage_limit,
    )


def run_simulate(args: argparse.Namespace) -> dict[str, Any]:
    """Open- and closed-loop simulation with the same noise; statistics and plots."""
    cfg = with_controller(args.tail, args.controller)
    s = cfg.simulation
    duration = args.duration if args.duration is not None else s.duration_s
    seed = args.seed if args.seed is not None else s.seed
    if not duration > s.settle_s:  # before the heavy imports: a bad value fails at once
        raise ValueError(f"--duration {duration} must exceed simulation.settle_s = {s.settle_s}")
    import numpy as np

    from ..control_design.tail_design import (
        control_problem,
        loop_margins,
        spillover_check,
        tuned_controller,
    )
    from ..simulation.open_closed import compare_loops

    problem = control_problem(cfg)
    tuned = tuned_controller(cfg, problem)
    off = tuned_controller(cfg, problem, "off")
    c = compare_loops(cfg, problem, off, tuned, duration, seed)
    closed = c.runs["closed"]
    summary: dict[str, Any] = {
        "controller": tuned.controller.name,
        "duration_s": duration,
        "seed": seed,
        "rate_hz": s.rate_hz,
        "delay_samples": s.delay_samples,
        "rms_open": c.rms["open"],
        "rms_closed": c.rms["closed"],
        "reduction_pct": c.reduction_pct,
        "lyapunov_rms_open": c.exact["open"].rms_A,
        "lyapunov_rms_closed": c.exact["closed"].rms_A,
        "lyapunov_reduction_pct": c.exact_reduction_pct,
        "first_mode_psd_peak_reduction_pct": c.peak_reduction_pct,
        "max_abs_voltage": float(np.max(np.abs(closed.V))),
        "rms_voltage": [float(v) for v in c.closed_rms_voltage],
        "saturated_fraction": closed.saturated_samples / len(closed.V),
        "sampled_loop_stable": c.exact["closed"].stable,
        **loop_margins(cfg, problem, tuned),
        "spillover": spillover_check(cfg, tuned),
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        summary["artifacts"] = [str(p) for p in _simulation_plots(args.out, problem, c)]
    return summary


def _simulation_plots(out: Path, problem, c: LoopComparison) -> list[Path]:
    import numpy as np

    from ..control_design.sampled_loop import displacement_psd
    from ..analysis.loop_plots import plot_displacement, plot_psd_open_closed, plot_voltages

    results, loops, dt, settle = c.runs, c.loops, c.dt, c.settle_samples
    f = np.linspace(0.5, min(0.45 / dt, 200.0), 800)
    exact = {k: displacement_psd(loop, f, dt) for k, loop in loops.items()}
    t = np.arange(len(results["open"].z_A)) * dt
    return [
        plot_displacement(
            out / "displacement_A.png", t, results["open"].z_A, results["closed"].z_A
        ),
        plot_voltages(out / "voltages.png", t, results["closed"].V),
        plot_psd_open_closed(
            out / "psd_A.png",
            results["open"].z_A[settle:],
            results["closed"].z_A[settle:],
            dt,
            f,
            exact,
            problem.plant.freq_hz,
        ),
    ]
