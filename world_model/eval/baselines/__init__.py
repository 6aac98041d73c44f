"""Table 2's baselines beside the model (world_model.eval.table2 runs them on the same clips and seeds):
rgb_only.py (the RGB-only twin of the world model, with post-hoc depth and normals), posthoc.py (those
estimators: learned ones from local weights, else the stand-in), frame_estimator.py (the offline
stand-in: a per-frame RGB -> depth + normals network, frame_net.py, trained on the same shards), bini_refine.py
(`--refine bini`: point clouds from BiNI-refined depth). The 4D Point-E baseline is its own package,
world_model.pointe.
"""
