"""A test-only source that fails on chosen episodes (registered by monkeypatching the registry)."""

from dataengine.sources.procedural import ProceduralSource


class FailingSource(ProceduralSource):
    class Params(ProceduralSource.Params):
        fail_on: list[int] = []

    def episode(self, index, seed):
        if index in self.params.fail_on:
            raise RuntimeError(f"simulated failure on episode {index}")
        return super().episode(index, seed)
