"""What a BiNI solve returns, shared by the NumPy (bini.py) and torch (bini_torch.py) solvers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class BiniResult:
    depth: np.ndarray           # [H,W] float64, 0 outside the mask (up to scale without a prior)
    log_depth: np.ndarray       # [N] unknowns in the graph's raster order
    iterations: int
    cg_iterations: int
    energies: list = field(default_factory=list)
    seconds: float = 0.0
