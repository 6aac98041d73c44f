# Real robot videos: a folder of videos and a folder of MCAP logs, annotated with depth, normals
# and optical flow (docs/real_videos.md, docs/estimators.md).
#   dataengine build recipes/real_videos.yaml            -> ./data/real_videos/
# Paths are relative to the working directory. Every option is validated before any work starts.
name: real_videos
seed: 0
sources:
  - name: videos                       # mp4/avi/mkv/webm in a folder (recursively); one file = one episode
    type: video
    params:
      paths: [data/raw/videos]
      num_frames: 49                   # the paper's 49 evenly spaced frames (or fps: 10)
      resize_short: 240                # shorter side to 240 px, then a centre crop
      crop: [240, 320]
      fov_deg: 60                      # videos carry no intrinsics: K is assumed (and said so in extra)
      instruction_file: sidecar        # a.mp4 -> a.txt / a.json; or an index: data/raw/videos/index.csv
      instruction: "do the task"       # fallback for videos without a sidecar
      embodiment: google robot         # the prompt is "[instruction] [robot name]"
  - name: logs                         # ROS 2 MCAP logs, read without ROS
    type: mcap
    params:
      paths: [data/raw/robot_logs]
      split: gap                       # file | gap | marker (with marker_topic)
      gap_s: 1.0
      # Topics are found by message type and encoding; name them when a log has several:
      # color_topic: /camera/color/image_raw
      # depth_topic: /camera/aligned_depth_to_color/image_raw
      # camera_info_topic: /camera/color/camera_info
      # joint_states_topic: /joint_states
      instruction_topic: /task/instruction
      num_frames: 49
      embodiment: franka
annotators:
  # Depth: sensor depth where the log has it (metric, marked so); nothing for plain videos.
  # For monocular videos use a model from a local weights folder (no downloads), e.g.
  #   {estimator: depth_anything, params: {weights: /models/depth-anything-v2-small, device: cuda}}
  - type: depth
    params: {estimator: sensor, if_missing: skip}
  # Normals from metric depth + K; for videos without depth use Marigold with latent blending:
  #   {estimator: marigold, params: {weights: /models/marigold-normals-lcm, device: cuda}}
  - type: normals
    params: {estimator: from_depth, if_missing: skip}
  - type: flow                         # forward + backward flow and the consistency mask
    params: {estimator: opencv_dis, params: {preset: medium}}
splits: {train: 0.95, val: 0.05}
shards: {max_samples: 32, max_bytes: 256MB, episodes_per_task: 4}
encoding: {rgb: png, depth: png16, normal: png16}
executor: {type: local, workers: 2}
on_error: skip                         # an unreadable video is counted in the manifest, not fatal
