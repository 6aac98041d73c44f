# A fast procedural dataset (seconds): ray-cast spheres with exact geometry, no simulator.
#   dataengine build recipes/procedural.yaml   -> ./data/procedural/
name: procedural
seed: 0
sources:
  - name: spheres
    type: procedural
    episodes: 24
    params:
      frames: 16
      height: 96
      width: 128
      cameras: [front, left]
annotators: []          # the procedural source has exact normals; see docs/recipes.md
splits: {train: 0.9, val: 0.1}
shards:
  max_samples: 32       # samples per shard at most
  max_bytes: 64MB       # and bytes per shard at most
  episodes_per_task: 4  # unit of scheduling, resume and completion records
encoding:
  rgb: png              # png (lossless) | h264 (PyAV, ~10x smaller)
  depth: png16          # 0.1 mm steps (falls back to float32 npy when a clip spans > 6.5 m)
  normal: png16
executor:
  type: local
  workers: 2
on_error: stop          # stop | skip (skipped episodes are counted in the manifest)
