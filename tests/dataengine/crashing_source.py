"""Test-only sources whose worker process dies (os._exit), to exercise executor retries."""

import os
from pathlib import Path

from dataengine.sources.procedural import ProceduralSource


class CrashOnceSource(ProceduralSource):
    """Kills its process the first time it reaches `crash_on`, then behaves (marker file)."""

    class Params(ProceduralSource.Params):
        crash_on: int = 0
        marker_dir: str
        always: bool = False

    def episode(self, index, seed):
        marker = Path(self.params.marker_dir) / f"crashed-{index}"
        if index == self.params.crash_on and (self.params.always or not marker.exists()):
            marker.touch()
            os._exit(17)
        return super().episode(index, seed)
