"""The RGB-only twin of the world model, sampled like the model (same clips, seeds, steps and
guidance), with depth and normals from post-hoc estimators (posthoc.py) on its predicted frames.

The twin is trained with `world-model train ... --modalities rgb`; at sampling time its first-frame
depth and normal conditioning is zero (the loader item's depth and normals are withheld), as in its
training (TesserActPipeline.predict_clip conditions on the run's modalities), so it sees only the
first RGB frame and the prompt.
"""

from __future__ import annotations

from pathlib import Path

from dataengine.api import InputError


class RGBOnlyBaseline:
    def __init__(self, run: Path, estimators):
        from world_model.diffusion.runs import load_pipeline

        self.pipe = load_pipeline(run)
        cfg, self.checkpoint, self.modalities = self.pipe.config, self.pipe.checkpoint, self.pipe.modalities
        if self.modalities != ("rgb",):
            raise InputError(f"{run}: the RGB-only baseline needs a run trained on RGB alone (world-model train "
                             f"... --modalities rgb); this one learnt {', '.join(self.modalities)}")
        self.size = (cfg["frames"], cfg["height"], cfg["width"])
        self.run, self.estimators = run, estimators

    def check_size(self, size: tuple[int, int, int]) -> None:
        """The twin must sample the clips the model samples: the same frames, height and width."""
        if self.size != tuple(size):
            raise InputError(f"{self.run}: the RGB-only run has frames x height x width {self.size}, the "
                             f"evaluated run {tuple(size)}: train the twin with the same preset and sizes")

    def describe(self) -> dict:
        return {"run": str(self.run), "checkpoint": self.checkpoint.name, "modalities": list(self.modalities),
                "estimators": self.estimators.describe()}

    def predict(self, item: dict, seed: int, steps: int | None) -> dict:
        """{"rgb", "depth", "depth_kind", "normal"} for a loader item's clip."""
        pred = self.pipe.predict_clip(item, seed=seed, steps=steps)
        est = self.estimators.estimate(pred["rgb"], item["K"].numpy())
        return {"rgb": pred["rgb"], **est}
