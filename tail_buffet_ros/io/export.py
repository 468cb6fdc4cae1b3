"""Exported arrays of the commands: ``.npz`` (numpy, no pickles) or ``.mat`` (MATLAB)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np


def write_arrays(path: Path, arrays: Mapping[str, object]) -> Path:
    """Write named arrays by suffix (``.mat`` for MATLAB, else ``.npz``); creates the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".mat":
        import scipy.io

        scipy.io.savemat(path, dict(arrays))
    else:
        np.savez(path, **{k: np.asarray(v) for k, v in arrays.items()})
    return path
