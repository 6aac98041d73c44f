"""Evaluation of the world model like the paper's tables: table2.py (4D generation: RGB, depth,
normals, point clouds against baselines); run.py (`world-model evaluate`)."""
