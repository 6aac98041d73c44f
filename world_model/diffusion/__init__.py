"""The RGB-DN video diffusion world model (paper Sec. 4.1-4.2; docs/world_model.md).

model.py (the transformer) · model_config.py (its size) · presets.py (tiny, small, paper: model,
training and codec in one table) · released.py (the released checkpoint layout) · pipeline.py
(TesserActPipeline; released folders wherever a run goes) · codec.py (pixel unshuffle, CogVideoX
VAE) · modality_images.py (depth/normal images and back) · schedule.py (objectives, each owning its
behaviour) · guidance.py (the two guidance rules) · batches.py (items to model inputs) · train.py
(the loop) · train_config.py (TrainConfig) · train_cli.py (`world-model train`) · train_state.py
(optimizer state and run identity in checkpoints) · distributed.py (DDP, FSDP) · curves.py (the
--rrd recording) · sample.py (the one sampler; inpainting an option) · generate.py and
sample_clips.py (`world-model generate` / `sample`) · runs.py (a run or released folder loaded for
sampling: load_run, load_pipeline) · moving_pixels.py (moving-pixel scores).
"""
