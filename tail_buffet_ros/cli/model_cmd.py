"""``tail-buffet model``: build (or load) the structural model, report it, write its artifacts."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any, TYPE_CHECKING

from ..config.tail import TailConfig

if TYPE_CHECKING:
    import numpy as np
    from ..structure.modal import ModalModel, Structure

log = logging.getLogger(__name__)


def planform_outline(config: TailConfig) -> np.ndarray:
    """Corners of the trapezoidal planform (4 x 2, m), counter-clockwise from the root LE."""
    import numpy as np

    g = config.geometry
    return np.array(
        [
            [0.0, 0.0],
            [g.root_chord, 0.0],
            [g.x_leading_edge(g.span) + g.tip_chord, g.span],
            [g.x_leading_edge(g.span), g.span],
        ]
    )


def static_patterns(rating: float, n_patches: int) -> dict[str, np.ndarray]:
    """Voltage patterns of the static check: every patch at + and - the actuators' rating
    (``control.voltage_limit``; 600 V, as in Fig. 5 of [1])."""
    import numpy as np

    ones = np.ones(n_patches)
    return {f"all +{rating:.0f} V": rating * ones, f"all -{rating:.0f} V": -rating * ones}


def export_modal_model(path: Path, modal: ModalModel, structure: Structure) -> Path:
    """Write the modal model of Eqs. (15)-(17) as ``.npz`` (no pickles)."""
    import numpy as np

    from ..io.export import write_arrays

    fe = structure.fe
    return write_arrays(
        path,
        dict(
            omega=modal.omega,
            freq_hz=modal.freq_hz,
            M=modal.M,
            C=modal.C,
            K=modal.K,
            B_piezo=modal.B_piezo,
            C_sensor=modal.C_sensor,
            C_monitor=modal.C_monitor,
            rayleigh=np.array(modal.rayleigh),
            patch_names=np.array(modal.patch_names),
            sensor_names=np.array(modal.sensor_names),
            monitor_name=np.array(modal.monitor_name),
            freq_open_hz=fe.freq_open_hz,
            capacitance_blocked=fe.capacitance_blocked,
            patch_area=fe.patch_area,
        ),
    )


def write_plots(out: Path, structure: Structure, modal: ModalModel) -> list[Path]:
    """Mode shapes and static deformation on the planform (PNG)."""
    import numpy as np

    from ..structure.mesh import patch_corners
    from ..analysis.model_plots import plot_fields

    cfg = structure.config
    locs = structure.evaluator.dof_locations
    mid = np.abs(locs[2]) < 1e-12
    xy = locs[:2, mid].T
    outline = planform_outline(cfg)
    patches = [patch_corners(cfg, j) for j in range(len(cfg.patches))]
    points = {p.name: (p.x, p.y) for p in cfg.sensors} | {
        cfg.monitor.name: (cfg.monitor.x, cfg.monitor.y)
    }
    n = modal.n_modes
    modes = structure.fe.uz_modes[mid, :n]
    titles = [f"mode {k + 1}: {f:.2f} Hz" for k, f in enumerate(modal.freq_hz)]
    paths = [
        plot_fields(
            out / "mode_shapes.png",
            xy,
            modes,
            titles,
            outline,
            patches,
            points,
            "w (mass-normalised)",
        )
    ]
    patterns = static_patterns(cfg.control.voltage_limit, len(cfg.patches))
    fields = np.column_stack([structure.static_deflection(v)[mid] for v in patterns.values()])
    tip = np.array([[cfg.monitor.x, cfg.monitor.y]])
    titles = [
        f"{name}: w_{cfg.monitor.name} = {structure.static_deflection_at(tip, v)[0] * 1e3:.3f} mm"
        for name, v in patterns.items()
    ]
    paths.append(
        plot_fields(
            out / "static_deformation.png",
            xy,
            fields * 1e3,
            titles,
            outline,
            patches,
            points,
            "w (mm)",
            ncols=2,
        )
    )
    return paths


def run_model(args: argparse.Namespace) -> dict[str, Any]:
    """Build or load the model of ``args.tail``; returns the JSON summary."""
    import numpy as np

    from ..structure.modal import Structure

    cfg: TailConfig = args.tail
    structure = Structure.from_config(cfg)
    modal = structure.modal_model()
    fe = structure.fe
    tip = np.array([[cfg.monitor.x, cfg.monitor.y]])
    per_volt = (
        structure.static_deflection_at(tip, np.ones(len(cfg.patches)))[0] if cfg.patches else 0.0
    )
    summary: dict[str, Any] = {
        "n_dof": fe.n_dof,
        "n_actuators": len(cfg.patches),
        "n_modes": modal.n_modes,
        "frequencies_hz": [round(f, 4) for f in modal.freq_hz.tolist()],
        "frequencies_open_circuit_hz": [
            round(f, 4) for f in fe.freq_open_hz[: modal.n_modes].tolist()
        ],
        "static_tip_deflection_per_volt_m": per_volt,
        "static_tip_deflection_at_rating_m": per_volt * cfg.control.voltage_limit,
        "capacitance_blocked_nF": [round(c * 1e9, 3) for c in fe.capacitance_blocked.tolist()],
        "rayleigh_a_b": list(modal.rayleigh),
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        files = [export_modal_model(args.out / "modal_model.npz", modal, structure)]
        files += write_plots(args.out, structure, modal)
        summary["artifacts"] = [str(p) for p in files]
        log.info("model: wrote %s", ", ".join(str(p) for p in files))
    return summary
