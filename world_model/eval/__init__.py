"""Evaluation of the world model like the paper's tables: table2.py (4D generation: RGB, depth,
normals, point clouds against baselines, baselines/); fvd.py and i3d.py (FVD from local I3D
weights); table3.py (monocular video to 4D scored as novel views: video_to_4d.py, render.py,
lpips_local.py, report3.py); run.py (`world-model evaluate`)."""
