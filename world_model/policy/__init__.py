"""Policies on the world model's states (issue 17; the paper's Sec. 4.3 and Table 4).

    protocol.py      PolicyModel protocol, the model registry (REGISTRY), make_policy(cfg)
    base.py          PolicyConfig (a model's typed config) and PolicyModule, what a model's file builds on
    pointnet.py      the paper's point-cloud inverse dynamics model (PointNet + text + 4-layer MLP)
    image_bc.py      Image-BC baseline (image + instruction -> action)
    image_id.py      UniPi-style 2D inverse dynamics (two RGB frames + instruction -> action)
    image_encoder.py the RGB models' conv encoder;  mlp.py  the 4-layer MLP head
    actions.py       7-DoF action <-> network targets (6-D rotation, gripper and half-turn twin logits), the loss
    text.py          instruction embeddings (offline MiniLM, mean-pooled)
    states.py        views -> point cloud (background/floor removed) and images; training noise
    demos.py         demonstrations (frame 0 + keyframes, actions) from shards via open_dataset
    training.py      the training loop;  run_folder.py  run folders, checkpoints, load_policy
    per_task.py      one model per task (`train --per-task`) acting as one policy; load_run
    ensemble.py      several training seeds of one model acting as one policy (`evaluate --ensemble`)
    train_cli.py     `world-model policy train` (the loop is training.py)
    config_options.py  the model configs' fields as `policy train` options and `--set FIELD=VALUE`
    oracle.py        the expert's recorded keyframes for an evaluation seed (oracle futures)
    rollout.py       one closed-loop episode;  evaluate.py  all tasks x episodes x policies
    table4.py        Wilson intervals, the paper's Table 4 layout and numbers
    recordings.py    rollouts as mp4 or rerun recordings
    evaluate_cli.py  `world-model policy evaluate`;  cli.py  the `policy` verb's sub-commands
"""
