"""Utilities every model in the project shares (dataengine's estimators and world_model's models):
device choice (device.py), local weight folders checked before loading and identified by content
(weights.py), run folders with safetensors checkpoints written atomically (checkpoint.py) and
seeding (seeding.py). Nothing here downloads."""
