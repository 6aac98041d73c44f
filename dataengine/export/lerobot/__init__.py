"""LeRobot v3.0 export: `export_lerobot` (writer.py) writes the episodes table (table.py), the
videos (video.py) and the statistics (stats.py); the layout both this and the LeRobot source use is
dataengine/lerobot_schema.py."""

from .writer import export_lerobot

__all__ = ["export_lerobot"]
