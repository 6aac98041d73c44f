"""Choosing the torch device for model-backed estimators."""

from __future__ import annotations

from ..errors import InputError


def resolve_device(name: str, what: str):
    import torch

    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"{what}: device {name!r} asked but torch sees no CUDA device "
                         f"(torch {torch.__version__}); use device: cpu")
    try:
        return torch.device(name)
    except RuntimeError as exc:
        raise InputError(f"{what}: bad device {name!r} ({exc})") from exc
