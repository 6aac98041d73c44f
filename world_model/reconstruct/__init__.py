"""Depth refinement by normal integration and 4D scene reconstruction (see docs/reconstruction.md)."""

from .bini import bini, solve_bini
from .pointcloud import log_rerun, write_clip_ply, write_ply
from .presets import PRESETS
from .temporal import ClipResult, reconstruct_clip

__all__ = ["bini", "solve_bini", "reconstruct_clip", "ClipResult", "write_ply", "write_clip_ply",
           "log_rerun", "PRESETS"]
