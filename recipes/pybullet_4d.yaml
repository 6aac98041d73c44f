# Robot clips for 4D reconstruction: the front camera (static, as the paper's RLBench and RT-1 views),
# exact metric depth, normals and exact optical flow (forward, backward, visibility) from the links'
# motion, 128x128, 8 frames per second of the expert.
#   dataengine build recipes/pybullet_4d.yaml
#   world-model reconstruct data/pybullet_4d --out out/pybullet_4d --preset rlbench --rrd out/4d.rrd
name: pybullet_4d
seed: 0
sources:
  - name: panda
    type: pybullet
    episodes: 12                      # 2 per task
    params:
      tasks: [pick_and_place, push_button, open_drawer, stack_blocks, close_box, lid_off]
      cameras: [front]
      height: 128
      width: 128
      fps: 8
      max_frames: 49
      flow: true
splits: {train: 1.0}
shards: {max_samples: 16, max_bytes: 256MB, episodes_per_task: 1}
encoding: {rgb: png, depth: png16, normal: png16}
executor: {type: local, workers: 2}
on_error: stop
