"""Run by test_lerobot.py under an interpreter that has lerobot: load an export with the real
LeRobotDataset and print what it returns for the first frame as one JSON line."""

import json
import sys

from lerobot.datasets.lerobot_dataset import LeRobotDataset

ds = LeRobotDataset("local/export", root=sys.argv[1])
item = ds[0]
print(json.dumps({"num_episodes": ds.num_episodes, "num_frames": ds.num_frames,
                  "depth_front_0": item["observation.depth.front"].tolist(),
                  "K_front_0": item["observation.K.front"].tolist(),
                  "rgb_front_0": item["observation.images.front"].tolist(),
                  "task_0": item["task"]}))
