# World-model training data from the engine itself (issue 36): every PyBullet task (the paper's nine
# Table-4 tasks and the four others), 700 scenes, four cameras, at the size and clip length the CPU
# presets train at: 64x64 (`small`; `tiny` resizes to 32x32) and 25 frames, which subsample exactly to
# the presets' 13 and 9 (every 2nd / 3rd frame).
#   dataengine build recipes/world_model.yaml    -> ./data/world_model/  (15.4 min on 2 cores, 522 MB:
#   2800 clips, 2544 train + 256 val, 1.3 s an episode with 2 workers; measured 2026-12-24)
#   python benchmarks/rgbdn_world_model.py --scaling --data data/world_model --json scaling.json
# Held out: the val split is whole episodes, and every episode's scene (layout, colours, textures,
# lighting, camera jitter, distractors) is drawn from its own seed, derived from (seed, source, index):
# val clips are scenes no training clip shows. Real-video clips are not mixed in: the shipped
# real_videos recipe reads the user's own folders (data/raw/...), so there is nothing to ship; mix a
# built real-video dataset at training time instead (world-model train A B --weights, docs/world_model.md).
name: world_model
seed: 36
sources:
  - name: panda
    type: pybullet
    episodes: 700                     # ~630 train (50x the quickstart's 12 episodes) + ~70 held out
    params:
      cameras: [front, left_shoulder, right_shoulder, wrist]
      height: 64
      width: 64
      max_frames: 25
splits: {train: 0.9, val: 0.1}
shards: {max_samples: 64, max_bytes: 256MB, episodes_per_task: 4}   # 4 episodes: the scaling shares' step
encoding: {rgb: png, depth: png16, normal: png16}
executor: {type: local, workers: 2}
on_error: skip                        # a scene whose expert fails 5 attempts is counted, not fatal
