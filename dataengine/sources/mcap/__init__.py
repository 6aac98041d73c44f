"""MCAP robot logs (ROS 2 / Foxglove): `McapSource` (log.py) reads episodes through the file's
index (index.py), picks topics (topics.py), reads frames (read.py) and decodes ROS images
(ros_images.py)."""

from .log import McapSource

__all__ = ["McapSource"]
