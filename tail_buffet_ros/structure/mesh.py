"""Mapped hexahedral mesh of the fin plate with the piezo patch layers on its faces.

The host plate is one element through the thickness; each patch is one element layer on its +z
face, its -z face or both, sharing the host's surface nodes (perfect bond, adhesive neglected as
in [1]). The in-plane grid is a tensor grid in (chord fraction xi, span y) mapped to the
trapezoid, x = x_le(y) + xi c(y); patch edges are grid lines, so patches conform to the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import ConfigError
from ..config.tail import TailConfig

if TYPE_CHECKING:
    from skfem import MeshHex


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
        Elements of each patch (both layers of a two-face one), in config order.
    z_mid, z_top, z_patch_top : float
        Host mid-surface, host top face (inner electrodes, grounded), top patches' outer face
        (driven electrodes).
    z_bottom, z_patch_bottom : float
        The same on the -z side.
    """

    mesh: MeshHex
    host_elements: np.ndarray
    patch_elements: tuple[np.ndarray, ...]
    z_mid: float
    z_top: float
    z_patch_top: float
    z_bottom: float = 0.0
    z_patch_bottom: float = 0.0

    @property
    def outer_faces(self) -> tuple[float, float]:
        """z of the driven electrodes: the patch layers' outer faces."""
        return self.z_patch_top, self.z_patch_bottom

    @property
    def inner_faces(self) -> tuple[float, float]:
        """z of the grounded electrodes: the host's faces."""
        return self.z_top, self.z_bottom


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


#: Thickness kept at a bevelled edge, as a fraction of the plate's: a sharp edge would collapse
#: the edge elements (zero Jacobian); 1 % adds 0.5 % of the bevel strips' mass.
EDGE_THICKNESS = 0.01


def thickness_profile(xi: np.ndarray, bevel: float) -> np.ndarray:
    """Local thickness over the plate thickness at chord fraction ``xi`` (linear edge bevels)."""
    if not bevel:
        return np.ones_like(xi)
    ramp = np.minimum(xi, 1.0 - xi) / bevel
    return np.clip(ramp, EDGE_THICKNESS, 1.0)


def planform_grid(config: TailConfig) -> tuple[np.ndarray, np.ndarray]:
    """Chord-fraction and span lines of the in-plane mesh, through every patch edge (and the
    ends of the edge bevels, so that the taper is linear within elements)."""
    patches, bevel = config.patches, config.geometry.edge_bevel
    xi = grid_with_breakpoints(
        [v for p in patches for v in (p.chord_start, p.chord_end)]
        + ([bevel, 1.0 - bevel] if bevel else []),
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
    faces = {f for p in patches for f in p.faces}
    t_p = config.piezo.thickness if patches else 0.0
    z_top, z_bottom = t_host / 2, -t_host / 2
    z_patch_top = z_top + t_p if "top" in faces else z_top
    z_patch_bottom = z_bottom - t_p if "bottom" in faces else z_bottom
    z_levels = np.unique([z_patch_bottom, z_bottom, z_top, z_patch_top])
    from skfem import MeshHex  # here: the planform helpers need no FE library

    tensor = MeshHex.init_tensor(xi, y, z_levels)
    centre = tensor.p[:, tensor.t].mean(axis=1)
    in_host = np.abs(centre[2]) < t_host / 2
    side = {"top": centre[2] > z_top, "bottom": centre[2] < z_bottom}
    in_patch = [
        np.any([side[f] for f in p.faces], axis=0)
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
    p[2] *= thickness_profile(p[0], geo.edge_bevel)  # patches lie on the full-thickness part
    p[0] = geo.x_leading_edge(p[1]) + p[0] * geo.chord(p[1])
    mesh = MeshHex(p, sub.t)
    return TailMesh(
        mesh=mesh,
        host_elements=new_index[np.flatnonzero(in_host)],
        patch_elements=tuple(new_index[np.flatnonzero(m)] for m in in_patch),
        z_mid=0.0,
        z_top=z_top,
        z_patch_top=z_patch_top,
        z_bottom=z_bottom,
        z_patch_bottom=z_patch_bottom,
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
