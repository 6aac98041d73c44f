"""Choosing the torch device, for estimators and world-model runs alike."""

from __future__ import annotations

from ..errors import InputError


def resolve_device(name: str, what: str):
    """torch.device for "auto" (CUDA when torch sees one, else CPU), "cpu", "cuda", "cuda:1", ...;
    InputError naming `what` when it is unusable, before any model is built."""
    import torch

    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"{what}: device {name!r} asked but torch sees no CUDA device "
                         f"(torch {torch.__version__}); use device: cpu")
    try:
        device = torch.device(name)
        torch.zeros(1, device=device)    # an unknown index (cuda:7) fails here, not mid-run
        return device
    except (RuntimeError, AssertionError) as exc:
        raise InputError(f"{what}: bad device {name!r} ({exc})") from exc
