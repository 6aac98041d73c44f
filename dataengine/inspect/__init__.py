"""Dataset inspection in rerun (docs/inspect.md): `log_sample`, `log_episode`, `inspect`."""

from .rrlog import log_clip, log_episode, log_robot, log_sample
from .run import first_episode, inspect, iter_samples, log_dataset

__all__ = ["first_episode", "inspect", "iter_samples", "log_clip", "log_dataset", "log_episode",
           "log_robot", "log_sample"]
