"""``tail-buffet layout``: actuator layout study (:mod:`..control_design.layout`)."""

from __future__ import annotations

import argparse
import json
from typing import Any, TYPE_CHECKING

from ..config.tail import LAYOUT_FACES as FACES
from ..quality import warn

if TYPE_CHECKING:
    from pathlib import Path

    from ..control_design.layout import Layout, Screened, Verified

#: Options of the candidate grid: (flag, type, default, allowed range, help).
GRID_OPTIONS = (
    ("rows", int, [3], (1, 6), "patch rows (default 3, the paper's nine-patch structure)"),
    ("columns", int, [3], (1, 6), "patch columns (default 3)"),
    ("chord_starts", float, [0.03, 0.08], (0.0, 1.0), "leading chord fractions of the grid"),
    ("chord_ends", float, [0.81, 0.9, 0.97], (0.0, 1.0), "trailing chord fractions of the grid"),
    ("span_starts", float, [0.0], (0.0, 1.0), "root-side span fractions of the grid"),
    ("span_ends", float, [0.38, 0.46, 0.56, 0.66], (0.0, 1.0), "tip-side span fractions"),
)


#: Single-valued options: (flag, type, default, allowed range, help).
SCALAR_OPTIONS = (
    ("chord_gap", float, 0.02, (0.0, 0.2), "chord fraction between columns"),
    ("span_gap", float, 0.01, (0.0, 0.2), "span fraction between rows"),
    ("max_added_mass", float, 0.25, (0.0, 2.0), "patch mass at most this fraction of the fin's"),
    ("max_patches", int, 12, (1, 36), "at most this many patches"),
    ("verify", int, 3, (0, 50), "best layouts verified on the configured mesh"),
    ("workers", int, 1, (1, 64), "Dask workers screening layouts (a local cluster)"),
)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``layout``."""
    for name, kind, default, (lo, hi), text in GRID_OPTIONS:
        parser.add_argument(
            _flag(name),
            type=kind,
            nargs="+",
            default=default,
            help=f"{text}; {lo:g} to {hi:g} (default {' '.join(map(str, default))})",
        )
    for name, kind, default, (lo, hi), text in SCALAR_OPTIONS:
        parser.add_argument(
            _flag(name), type=kind, default=default, help=f"{text}; {lo:g} to {hi:g} ({default})"
        )
    parser.add_argument("--faces", nargs="+", choices=FACES, default=list(FACES))
    parser.add_argument(
        "--screen-mesh",
        type=int,
        default=16,
        help="in-plane elements each way of the screening mesh (default 16; 0: the config's)",
    )


def _checked(args: argparse.Namespace) -> None:
    for name, _, _, (lo, hi), _ in GRID_OPTIONS:
        values = getattr(args, name)
        if not all(lo <= v <= hi for v in values):
            raise ValueError(f"{_flag(name)} {values}; allowed: {lo:g} to {hi:g}")
    for name, _, _, (lo, hi), _ in SCALAR_OPTIONS:
        value = getattr(args, name)
        if not lo <= value <= hi:
            raise ValueError(f"{_flag(name)} {value}; allowed: {lo:g} to {hi:g}")
    if args.screen_mesh != 0 and not 4 <= args.screen_mesh <= 400:
        raise ValueError(f"--screen-mesh {args.screen_mesh}; allowed: 0 or 4 to 400")


def _layout_json(layout: Layout | None) -> dict[str, Any] | None:
    if layout is None:
        return None
    return {
        "rows": layout.rows,
        "columns": layout.columns,
        "chord": list(layout.chord),
        "span": list(layout.span),
        "face": layout.face,
        "chord_gap": layout.chord_gap,
        "span_gap": layout.span_gap,
    }


def _pct(x: float | None) -> float | None:
    return None if x is None else 100 * x


def _screened_json(s: Screened) -> dict[str, Any]:
    return {
        "layout": s.layout.label,
        "added_mass_pct": _pct(s.added_mass_fraction),
        "lqr_bound_pct": _pct(s.bound),
        "seconds": s.seconds,
        **({"note": s.note} if s.note else {}),
        **({"warnings": s.warnings} if s.warnings else {}),
    }


def _verified_json(v: Verified) -> dict[str, Any]:
    return {
        "layout": "config" if v.layout is None else v.layout.label,
        "added_mass_pct": _pct(v.added_mass_fraction),
        "lqr_bound_pct": _pct(v.bound),
        "reduction_pct": _pct(v.reduction),
        "max_3sigma_voltage": v.max_3sigma_voltage,
        "spillover_stable": v.spillover_stable,
        "spillover_reduction_pct": _pct(v.spillover_reduction),
        "seconds": v.seconds,
        **({"warnings": v.warnings} if v.warnings else {}),
    }


def patches_yaml(cfg, layout: Layout) -> str:
    """The layout's ``patches:`` block, ready to paste into a tail config."""
    lines = ["patches:"]
    for p in layout.patches(cfg):
        lines.append(
            f"  - {{name: {p.name}, chord_start: {p.chord_start:g}, chord_end: {p.chord_end:g}, "
            f"y_start: {p.y_start:.4f}, y_end: {p.y_end:.4f}, face: {p.face}}}"
        )
    return "\n".join(lines) + "\n"


def run_layout(args: argparse.Namespace) -> dict[str, Any]:
    """Run the study; JSON summary, the best layout as YAML, plots."""
    from ..control_design.layout import pareto_front

    _checked(args)
    layouts, study = _run(args)
    usable = [s for s in study.screened if s.bound is not None]
    front = pareto_front([(s.added_mass_fraction, s.bound) for s in usable])
    summary = _summary(args, layouts, study, usable, front)
    if args.out is not None:
        summary["artifacts"] = [str(p) for p in _artifacts(args, summary, study, usable, front)]
    return summary


def _run(args: argparse.Namespace) -> tuple[list, Any]:
    """The candidate layouts of the arguments and the study over them."""
    from ..control_design.layout import candidates, run_study

    layouts = candidates(
        args.rows,
        args.columns,
        args.chord_starts,
        args.chord_ends,
        args.span_starts,
        args.span_ends,
        args.faces,
        args.chord_gap,
        args.span_gap,
    )
    if not layouts:
        raise ValueError("no candidate layout: every chord or span start is above its end")
    kw = dict(
        max_added_mass=args.max_added_mass,
        max_patches=args.max_patches,
        mesh=args.screen_mesh or None,
        n_verify=args.verify,
    )
    if args.workers > 1:  # on the study engine: a local Dask cluster of that many workers
        from ..study.cluster import cluster_map, study_client

        with study_client("local", args.workers) as client:
            return layouts, run_study(
                args.tail, layouts, mapper=cluster_map(client, "layout-screen"), **kw
            )
    return layouts, run_study(args.tail, layouts, **kw)


def _summary(args, layouts, study, usable, front) -> dict[str, Any]:
    """The JSON summary: constraints, refused, screened, Pareto front, verified, best."""
    cfg = args.tail
    summary: dict[str, Any] = {
        "controller": cfg.control.controller,
        "constraints": {
            "max_added_mass_pct": 100 * args.max_added_mass,
            "max_patches": args.max_patches,
            "voltage_limit": cfg.control.voltage_limit,
        },
        "screen_mesh": args.screen_mesh or None,
        "n_candidates": len(layouts),
        "n_refused": len(study.refused),
        "refused": [{"layout": lay.label, "reason": why} for lay, why in study.refused],
        "screened": [_screened_json(s) for s in study.screened],
        "pareto_front": [_screened_json(usable[i]) for i in front],
        "verified": [_verified_json(v) for v in study.verified],
        "config_layout": _verified_json(study.config_layout),
        "best": None,
    }
    if study.best is None:
        warn("layout: no verified layout kept a stable loop on the spillover plant")
        return summary
    b = study.best
    summary["best"] = {
        **_verified_json(b),
        "parameters": _layout_json(b.layout),
        "patches_yaml": patches_yaml(cfg, b.layout),
    }
    c = study.config_layout
    if c.reduction is not None and b.reduction is not None and b.reduction < c.reduction:
        summary["best"]["note"] = "the config's own layout does better"
    return summary


def _artifacts(args, summary, study, usable, front) -> list[Path]:
    """``layout.json``, ``layouts.png`` (the 12 best bounds on the planform),
    ``layout_pareto.png`` and ``best_patches.yaml`` in ``args.out``."""
    from ..analysis.study_plots import plot_layouts, plot_layout_pareto
    from ..cli.model_cmd import planform_outline
    from ..structure.mesh import patch_corners
    from ..control_design.layout import layout_config

    cfg, out = args.tail, args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "layout.json").write_text(json.dumps(summary, indent=2) + "\n")
    artifacts = [out / "layout.json"]
    top = sorted(usable, key=lambda s: -s.bound)[:12]
    if top:
        corners = []
        for s in top:
            lc = layout_config(cfg, s.layout)
            corners.append([patch_corners(lc, j) for j in range(len(lc.patches))])
        artifacts.append(
            plot_layouts(
                out / "layouts.png",
                planform_outline(cfg),
                corners,
                [100 * s.bound for s in top],
                [f"{s.layout.label}\n{100 * s.added_mass_fraction:.0f} % mass" for s in top],
            )
        )
        config_point = (
            100 * study.config_layout.added_mass_fraction,
            _pct(study.config_layout.reduction),
            _pct(study.config_layout.bound),
        )
        artifacts.append(
            plot_layout_pareto(
                out / "layout_pareto.png",
                [(100 * s.added_mass_fraction, 100 * s.bound, s.layout.face) for s in usable],
                [(100 * usable[i].added_mass_fraction, 100 * usable[i].bound) for i in front],
                [
                    (100 * v.added_mass_fraction, 100 * v.reduction)
                    for v in study.verified
                    if v.reduction is not None
                ],
                config_point,
                100 * args.max_added_mass,
                cfg.control.controller,
            )
        )
    if study.best is not None:
        (out / "best_patches.yaml").write_text(summary["best"]["patches_yaml"])
        artifacts.append(out / "best_patches.yaml")
    return artifacts
