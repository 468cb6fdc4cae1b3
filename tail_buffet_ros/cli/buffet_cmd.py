"""``tail-buffet buffet``: buffet cross-PSD, POD, colorizing filters and their state space."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any, TYPE_CHECKING

from ..config.tail import TailConfig
from .arguments import add_export

if TYPE_CHECKING:
    from ..buffet.model import BuffetModel

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``buffet`` beyond the common ones."""
    add_export(parser, "omega (rad/s), S_FF (target), points, A_w, B_w, C_w")
    parser.add_argument(
        "--export-psd",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the target S_FF in the measured-file format (.npz or .csv)",
    )


def export_buffet(path: Path, model: BuffetModel) -> Path:
    """Target spectrum and state space of the buffet loads."""
    from ..io.export import write_arrays

    f, s = model.filters, model.spectrum
    arrays = {
        "omega": s.omega,
        "S_FF": s.S,
        "points": s.points,
        "A_w": f.A_w,
        "B_w": f.B_w,
        "C_w": f.C_w,
    }
    return write_arrays(path, arrays)


def run_buffet(args: argparse.Namespace) -> dict[str, Any]:
    """Build the buffet model of ``args.tail``; returns the JSON summary."""
    import numpy as np

    from ..buffet.model import PSD_ERROR_TOLERANCE, build_buffet_model
    from ..buffet.psd_file import write_cross_spectrum

    cfg: TailConfig = args.tail
    model = build_buffet_model(cfg)
    b, a = cfg.buffet, cfg.aero
    summary: dict[str, Any] = {
        "source": b.source,
        "n_points": model.spectrum.n_points,
        "retained_modes": model.modes.n_modes,
        "energy_fraction": model.modes.retained_energy,
        "energy_fraction_target": b.energy_fraction,
        "filter_order": b.filter_order,
        "n_states": model.n_states,
        "psd_rel_error": model.psd_rel_error,
        "psd_rel_error_tolerance": PSD_ERROR_TOLERANCE,  # above it: a warning, the fit is off
        "filters_stable": bool(np.all(model.filters.poles.real < 0)),
        "band_hz": list(b.band_hz),
    }
    if b.source == "synthetic":
        f_p = b.synthetic.peak_frequency_hz(a.airspeed)
        summary.update(
            {
                "peak_frequency_hz": f_p,
                "frequency_parameter": b.synthetic.peak_frequency_parameter,
                "frequency_parameter_on_fin_chord": f_p * cfg.geometry.mean_chord / a.airspeed,
                "cp_rms": b.synthetic.cp_rms,
            }
        )
    if args.export is not None:
        summary["export"] = str(export_buffet(args.export, model))
    if args.export_psd is not None:
        summary["export_psd"] = str(write_cross_spectrum(args.export_psd, model.spectrum))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        summary["artifacts"] = [str(p) for p in _plots(args.out, cfg, model)]
    return summary


def _plots(out: Path, cfg: TailConfig, model: BuffetModel) -> list[Path]:
    from ..structure.modal import Structure
    from ..analysis.model_plots import plot_pod, plot_spectra

    natural = Structure.from_config(cfg).fe.freq_hz[: cfg.modal.n_modes]
    N = model.spectrum.n_points
    pairs = [(0, 1), (0, N // 2), (0, N - 1)]
    s = model.spectrum
    return [
        plot_spectra(
            out / "target_spectra.png",
            s.omega,
            s.S,
            pairs,
            natural,
            title="buffet loads: target cross-PSD",
        ),
        plot_spectra(
            out / "filter_fit.png",
            s.omega,
            s.S,
            pairs,
            natural,
            fitted=model.filters.cross_spectrum(s.omega),
            title=f"filter fit, error {100 * model.psd_rel_error:.2f} %",
        ),
        plot_pod(
            out / "pod_eigenvalues.png", s.omega, model.modes.eigenvalues, model.modes.energy_share
        ),
    ]
