"""Entity paths of an inspection recording (docs/inspect.md lists them; tests check them).

Each episode gets its own subtree, so several episodes in one recording never overwrite each other;
cameras of one episode share that episode's world.
"""

from __future__ import annotations


def world(ep: str) -> str:
    return f"{ep}/world"


def camera(ep: str, cam: str) -> str:
    """Transform3D (world <- camera) per frame."""
    return f"{ep}/world/cameras/{cam}"


def image(ep: str, cam: str, layer: str | None = None) -> str:
    """Pinhole at image(); rgb, depth, normal, flow, segmentation images below it."""
    base = f"{ep}/world/cameras/{cam}/image"
    return base if layer is None else f"{base}/{layer}"


def points(ep: str, cam: str) -> str:
    return f"{ep}/world/points/{cam}"


def end_effector(ep: str) -> str:
    return f"{ep}/world/end_effector"


def plot(ep: str, name: str) -> str:
    return f"{ep}/plots/{name}"


def text(ep: str, name: str) -> str:
    return f"{ep}/text/{name}"
