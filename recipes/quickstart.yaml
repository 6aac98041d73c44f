# Quickstart: a small synthetic RGB-DN robot dataset, under 2 minutes on 2 cores.
#   dataengine build recipes/quickstart.yaml        -> ./data/quickstart/
# A Franka Panda does 6 PyBullet tasks with scripted experts; every frame has exact metric depth,
# geometric normals, instance segmentation, camera intrinsics/poses and the 7-DoF action.
name: quickstart
seed: 0
sources:
  - name: panda
    type: pybullet
    episodes: 12                      # round-robin over the tasks below
    params:
      tasks: [pick_and_place, stack_blocks, open_drawer, push_button, close_box, lid_off]
      cameras: [front, wrist]
      height: 96
      width: 96
      max_frames: 24                  # frames per episode at most (subsampled evenly)
splits: {train: 0.75, val: 0.25}
shards:
  max_samples: 32                     # samples per shard at most
  max_bytes: 64MB                     # and bytes per shard at most
  episodes_per_task: 1                # unit of scheduling, resume and completion records
encoding:
  rgb: png                            # png (lossless) | h264 (PyAV, ~6x smaller)
  depth: png16                        # 0.1 mm steps (float32 npy when a clip spans > 6.5 m)
  normal: png16
executor:
  type: local
  workers: 2
on_error: stop                        # stop | skip (skipped episodes are counted in the manifest)
