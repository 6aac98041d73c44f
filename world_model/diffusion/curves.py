"""Training's rerun recording (`world-model train --rrd PATH`): the loss curves (total, per
modality, gradient norm) on the "step" timeline, and at every checkpoint the current model's
prediction for a training clip (RGB | depth | normals over the truth) on the "frame" timeline."""

from __future__ import annotations

from pathlib import Path

import torch

from . import batches


class Curves:
    """Loss curves and sample videos in one rerun recording."""

    def __init__(self, path: Path):
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream("world_model_train")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.rec.set_sinks(rr.FileSink(str(path)))

    def log(self, row: dict) -> None:
        self.rec.set_time("step", sequence=row["step"])
        for name in ("loss", "rgb", "depth", "normal", "grad_norm"):
            self.rec.log(f"train/{name}", self.rr.Scalars(row[name]))

    def log_sample(self, trainer, batch: dict, steps: int = 10) -> None:
        """The current model's prediction for the batch's first clip (RGB | depth | normals over the
        truth), as images on the "frame" timeline under samples/step_N."""
        from . import modality_images as M
        from .sample import Guidance, sample

        one = {k: (v[:1] if hasattr(v, "shape") or isinstance(v, list) else v) for k, v in batch.items()}
        b = batches.make_batch(one, trainer.codec)
        text = trainer.text(b.prompts).to(trainer.device)
        z = sample(trainer.model.eval(), trainer.schedule, b.cond[:, :1].to(trainer.device), b.z.shape[1], text,
                   seed=0, steps=steps, guidance=Guidance(1.0, 1.0))
        trainer.model.train()
        pred, truth = batches.decode(trainer.codec, z.cpu())[0], batches.images(one)[0]
        for t in range(pred.shape[0]):
            self.rec.set_time("frame", sequence=t)
            rows = [torch.cat([v[t, 0:3], v[t, 3:6], v[t, 6:9]], dim=2) for v in (pred, truth)]
            img = M.image_to_rgb(torch.cat(rows, dim=1)[None, None])[0, 0].permute(1, 2, 0).numpy()
            self.rec.log(f"samples/step_{trainer.step:06d}", self.rr.Image(img))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


