"""Mapped hexahedral mesh of the fin plate with the piezo patch layer on its +z face.

The host plate is one element through the thickness; each patch is one element layer on top of it,
sharing the host's surface nodes (perfect bond, adhesive neglected as in [1]). The in-plane grid is
a tensor grid in (chord fraction xi, span y) mapped to the trapezoid, x = x_le(y) + xi c(y); patch
edges are grid lines, so patches conform to the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem import MeshHex

from ..exceptions import ConfigError
from ..io.config import TailConfig


@dataclass(frozen=True)
class TailMesh:
    """The hex mesh and its regions.

    Attributes
    ----------
    mesh : skfem.MeshHex
        Trilinear hexahedra, physical coordinates (m).
    host_elements : ndarray of int
        Elements of the host plate.
    patch_elements : tuple of ndarray of int
        Elements of each patch, in config order.
    z_mid, z_top, z_patch_top : float
        Host mid-surface, host top face (bottom electrodes), patch top face (top electrodes).
    """

    mesh: MeshHex
    host_elements: np.ndarray
    patch_elements: tuple[np.ndarray, ...]
    z_mid: float
    z_top: float
    z_patch_top: float


def grid_with_breakpoints(
    breaks: list[float], lo: float, hi: float, n: int, key: str
) -> np.ndarray:
    """Node coordinates of ``n`` elements on [lo, hi] that include every breakpoint.

    Elements go to the intervals between breakpoints in proportion to their length (largest
    remainder), at least one each, so the spacing stays as uniform as the breakpoints allow.
    """
    pts = np.unique(np.clip(np.array([lo, hi] + list(breaks), dtype=float), lo, hi))
    pts = pts[np.concatenate([[True], np.diff(pts) > 1e-9 * (hi - lo)])]
    pts[-1] = hi
    lengths = np.diff(pts)
    if len(lengths) > n:
        raise ConfigError(
            f"config: {key} = {n} is invalid; allowed: at least {len(lengths)} "
            f"elements, one per interval between patch edges"
        )
    share = lengths / lengths.sum() * n
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < n:  # largest remainder, among intervals that are not already over share
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > n:
        candidates = np.where(counts > 1)[0]
        counts[candidates[np.argmin((share - counts)[candidates])]] -= 1
    return np.concatenate(
        [np.linspace(a, b, c + 1)[:-1] for a, b, c in zip(pts[:-1], pts[1:], counts)] + [[hi]]
    )


def planform_grid(config: TailConfig) -> tuple[np.ndarray, np.ndarray]:
    """Chord-fraction and span lines of the in-plane mesh, through every patch edge."""
    patches = config.patches
    xi = grid_with_breakpoints(
        [v for p in patches for v in (p.chord_start, p.chord_end)],
        0.0,
        1.0,
        config.mesh.n_chord,
        "mesh.n_chord",
    )
    y = grid_with_breakpoints(
        [v for p in patches for v in (p.y_start, p.y_end)],
        0.0,
        config.geometry.span,
        config.mesh.n_span,
        "mesh.n_span",
    )
    return xi, y


def build_mesh(config: TailConfig) -> TailMesh:
    """Mesh the host plate and the patch layer of ``config`` (see module docstring)."""
    geo, patches = config.geometry, config.patches
    xi, y = planform_grid(config)
    t_host = geo.thickness
    z_levels = [-t_host / 2, t_host / 2]
    if patches:
        z_levels.append(t_host / 2 + config.piezo.thickness)
    tensor = MeshHex.init_tensor(xi, y, np.array(z_levels))
    centre = tensor.p[:, tensor.t].mean(axis=1)
    in_host = centre[2] < t_host / 2
    in_patch = [
        (~in_host)
        & (centre[0] > p.chord_start)
        & (centre[0] < p.chord_end)
        & (centre[1] > p.y_start)
        & (centre[1] < p.y_end)
        for p in patches
    ]
    keep = in_host | np.any(in_patch, axis=0) if patches else in_host
    kept = np.flatnonzero(keep)
    new_index = -np.ones(tensor.t.shape[1], dtype=np.int64)
    new_index[kept] = np.arange(len(kept))
    sub = tensor.restrict(kept, skip_boundaries=True, skip_subdomains=True)
    p = sub.p.copy()
    p[0] = geo.x_leading_edge(p[1]) + p[0] * geo.chord(p[1])
    mesh = MeshHex(p, sub.t)
    return TailMesh(
        mesh=mesh,
        host_elements=new_index[np.flatnonzero(in_host)],
        patch_elements=tuple(new_index[np.flatnonzero(m)] for m in in_patch),
        z_mid=0.0,
        z_top=t_host / 2,
        z_patch_top=z_levels[-1],
    )


def patch_corners(config: TailConfig, index: int) -> np.ndarray:
    """Planform corners (4 x 2, m) of patch ``index``, counter-clockwise."""
    geo, p = config.geometry, config.patches[index]
    corners = [
        (p.chord_start, p.y_start),
        (p.chord_end, p.y_start),
        (p.chord_end, p.y_end),
        (p.chord_start, p.y_end),
    ]
    return np.array([(geo.x_leading_edge(y) + xi * geo.chord(y), y) for xi, y in corners])


def polygon_area(corners: np.ndarray) -> float:
    """Shoelace area of a planar polygon (N x 2)."""
    x, y = corners[:, 0], corners[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
