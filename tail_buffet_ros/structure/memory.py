"""Memory estimate of the FE build, checked against the machine before allocating.

A valid config can still describe a model too big for the machine (a 400 x 400 mesh validates
and died of memory after 25 s). :func:`check_fe_memory` runs at the start of the FE build
(``load_config`` stays cheap) and refuses, in one line naming the keys, a model whose estimated
peak exceeds the memory available now (``io.resources``).

Calibration (peak RSS increase over the imported process, ``resource.getrusage`` around
``solve_fe_model`` / ``pressure_influence`` with ``workers=1``, default tail, 2-core 24 GB
machine, numpy/scipy/skfem/panelaero of requirements.txt):

========================  ========  ========  =========  ==========
FE mesh (9 patches)       n_dof     counted   measured   estimate
========================  ========  ========  =========  ==========
8 x 8                      1839      1893      29 MB      31 MB
16 x 16                    6671      6779     113 MB     129 MB
28 x 28 (default)         19821     20010     411 MB     427 MB
40 x 40                   39765     40026     875 MB     912 MB
56 x 28                   39045     39414     864 MB     897 MB
12 x 12, no patches        3204      3204      51 MB      56 MB
20 x 20, 200 modes        10212     10347     249 MB     267 MB
========================  ========  ========  =========  ==========

The FE peak is ~2.1 kB x n_dof x ln(n_dof) (assembly of the 20-node hexes with 4^3 Gauss
points and the sparse LU fill of MMD_ATA) plus the Lanczos basis, 2 n_modes + 1 vectors of n_dof
doubles, held twice. n_dof is counted exactly from the mesh grid (no mesh is built).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..io.resources import check_memory
from .mesh import planform_grid

#: FE peak per n_dof ln(n_dof) (bytes), fitted to the table above.
FE_BYTES_PER_DOF_LOG = 2.1e3


def _grid_counts(config: Any) -> tuple[int, int, list[np.ndarray]]:
    """Element counts (chordwise, spanwise) and the patch-cell mask of each patch layer of the
    in-plane grid (one per face that carries patches)."""
    xi, y = planform_grid(config)  # the same grid build_mesh will use
    xc, yc = 0.5 * (xi[1:] + xi[:-1]), 0.5 * (y[1:] + y[:-1])
    masks = {}
    for p in config.patches:
        cells = ((xc > p.chord_start) & (xc < p.chord_end))[:, None] & (
            (yc > p.y_start) & (yc < p.y_end)
        )[None, :]
        for face in p.faces:
            masks[face] = masks.get(face, np.zeros_like(cells)) | cells
    return len(xc), len(yc), list(masks.values())


def fe_dof_count(config: Any) -> int:
    """Free-DOF count of the FE model of ``config`` (within a few per cent, no mesh built).

    Host: one 20-node hex layer, 3 (nx+1)(ny+1) vertex/vertical-edge nodes plus 2 (2 nx ny + nx
    + ny) in-plane edge nodes, less the 3 (nx+1) + 2 nx clamped at the root. Each patch cell adds
    a layer on its face: its outer vertices and vertical edges (2 per vertex touched) and outer
    in-plane edges; the vertical-edge nodes carry a potential.
    """
    nx, ny, masks = _grid_counts(config)
    host = 3 * (nx + 1) * (ny + 1) + 2 * (2 * nx * ny + nx + ny) - (3 * (nx + 1) + 2 * nx)
    total = 3 * host
    for mask in masks:
        vert = np.zeros((nx + 1, ny + 1), dtype=bool)
        for dx in (0, 1):
            for dy in (0, 1):
                vert[dx : dx + nx, dy : dy + ny] |= mask
        edge_x = np.zeros((nx, ny + 1), dtype=bool)  # chordwise edges
        edge_x[:, :-1] |= mask
        edge_x[:, 1:] |= mask
        edge_y = np.zeros((nx + 1, ny), dtype=bool)  # spanwise edges
        edge_y[:-1] |= mask
        edge_y[1:] |= mask
        n_vert = int(vert.sum())
        total += 3 * (2 * n_vert + int(edge_x.sum()) + int(edge_y.sum())) + n_vert
    return total


def fe_memory_estimate(config: Any) -> tuple[int, float]:
    """(n_dof, estimated peak bytes) of ``structure.fe_model.solve_fe_model``."""
    n = fe_dof_count(config)
    k = config.modal.n_modes_computed
    lanczos = 2 * (2 * k + 1) * n * 8.0
    return n, FE_BYTES_PER_DOF_LOG * n * math.log(max(n, 2)) + lanczos


def check_fe_memory(config: Any, available: float | None = None) -> None:
    """Refuse (ConfigError) an FE model whose estimated peak exceeds the available memory."""
    n_dof, need = fe_memory_estimate(config)
    m = config.mesh
    what = f"tail.mesh.n_chord x n_span = {m.n_chord} x {m.n_span} ({n_dof} DOFs)"
    check_memory(what, need, "a coarser mesh", available)
