"""A workaround for bf16 training steps on the CPU.

oneDNN's bf16 Conv3d weight gradient on the CPU (torch 2.13.0+cpu, one intra-op thread) comes out
NaN in about half of otherwise identical runs: the DN head's convolutions, a finite loss, NaN
gradients (measured with benchmarks/paper_gpu.py --tiny: 2 of 4 runs with one thread; 0 of 6 with
two; 0 of 5 with oneDNN off). CPU bf16 steps exist to test the GPU path, not for speed, so they run
without oneDNN; GPU steps and fp32 steps are untouched.
"""

from __future__ import annotations

import contextlib

import torch


def step_context(device: torch.device, precision: str):
    """The context a training step's forward and backward run in."""
    if torch.device(device).type == "cpu" and precision == "bf16":
        return torch.backends.mkldnn.flags(enabled=False)
    return contextlib.nullcontext()
