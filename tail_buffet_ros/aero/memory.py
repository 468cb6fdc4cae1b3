"""Memory estimate of the DLM build, checked against the machine before allocating
(:func:`check_aero_memory`, at the start of the aerodynamic build; ``io.resources``).

Calibration (peak RSS increase over the imported process, ``resource.getrusage`` around
``pressure_influence`` with ``workers=1``, default tail, 2-core 24 GB machine, panelaero of
requirements.txt):

========================  ======  ===============  ==========
DLM panels (mirrored)       n      measured (MB)    estimate
========================  ======  ===============  ==========
16 x 12 (default)           384         77             73
32 x 24                    1536       1125           1170
48 x 36                    3456       5319           5924
========================  ======  ===============  ==========

The DLM peak of one process is ~480 bytes x n^2 (n = all panels, image included; panelaero's
kernel keeps some thirty complex n x n arrays alive), times the number of parallel workers, plus
the table of n_k complex n_real x n_real matrices (held twice while concatenated).
"""

from __future__ import annotations

import os
from typing import Any

from ..io.resources import check_memory

#: DLM peak per squared panel count of one process (bytes), fitted to the table above.
DLM_BYTES_PER_PANEL_PAIR = 480.0


def aero_memory_estimate(config: Any, workers: int | None = None) -> tuple[int, float]:
    """(panels incl. image, estimated peak bytes) of the DLM influence matrices."""
    a = config.aero
    n_real = a.panels.n_chord * a.panels.n_span
    n = n_real * (2 if a.reflection_plane else 1)
    n_k = a.reduced_frequencies.n
    if workers is None:
        workers = a.workers or os.cpu_count() or 1
    workers = max(1, min(workers, n_k))
    return n, workers * DLM_BYTES_PER_PANEL_PAIR * n * n + 2 * n_k * 16.0 * n_real * n_real


def check_aero_memory(config: Any, available: float | None = None) -> None:
    """Refuse (ConfigError) a DLM build whose estimated peak exceeds the available memory."""
    n, need = aero_memory_estimate(config)
    p = config.aero.panels
    what = (
        f"tail.aero.panels n_chord x n_span = {p.n_chord} x {p.n_span} ({n} panels with the image)"
    )
    check_memory(what, need, "fewer panels (or aero.workers = 1)", available)
