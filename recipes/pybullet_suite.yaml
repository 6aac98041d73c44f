# The synthetic half of the paper's dataset, scaled to one machine: every PyBullet task, five
# cameras at 256x256, Colosseum-style scene randomisation (on by default; see docs/pybullet.md).
#   dataengine build recipes/pybullet_suite.yaml [--workers N | --executor ray]
name: pybullet_suite
seed: 0
sources:
  - name: panda
    type: pybullet
    episodes: 130                     # 10 per task (13 tasks, round-robin)
    params:
      cameras: [front, overhead, left_shoulder, right_shoulder, wrist]
      height: 256
      width: 256
      max_frames: 49                  # the paper's clip length
splits: {train: 0.9, val: 0.1}
shards: {max_samples: 64, max_bytes: 512MB, episodes_per_task: 2}   # 65 tasks: even load on workers; encoding overlaps the next episode
encoding: {rgb: png, depth: png16, normal: png16}
executor: {type: local, workers: 2}
on_error: skip
