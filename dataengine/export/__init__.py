"""Interchange: export a dataset to LeRobot v3 or MCAP (docs/interchange.md)."""

from __future__ import annotations

from ..errors import InputError


def export(source, to: str, out, episodes: int | None = None,
           modalities: list[str] | None = None) -> str:
    """Export `source` (a dataset folder or URL) to format `to`; returns a one-line summary."""
    if to == "mcap":
        from .mcap import export_mcap

        return export_mcap(source, out, episodes)
    if to == "lerobot":
        from .lerobot import export_lerobot

        return export_lerobot(source, out, episodes, modalities)
    raise InputError(f"export: unknown target {to!r}; known: lerobot, mcap")
