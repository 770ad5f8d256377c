# The CI grid: the whole pipeline (two augmentations x two seeds on cartpole_balance) in a few
# minutes on 2 CPU cores. Everything equals the paper's defaults (table:DMC) except the overrides
# below, allowed here and only here:
#   train_frames 2000 (paper: 1.5M), seed_frames 1000 (paper: 4000), num_expl_steps 500 (paper: 2000),
#   batch_size 16 (paper: 256), eval every 2000 frames with 1 episode (paper: every 10k frames, 10 episodes).
# Its cost per run on one CPU core: about 2,000 rendered frames at 15-40 ms and 250 updates at batch 16.
study: micro
description: "CI micro-grid: no augmentation vs PadCrop on cartpole_balance, tiny budget"
tasks: [cartpole_balance]
seeds: 2
train_frames: 2000
eval:
  every_frames: 2000
  episodes: 1
agent:
  seed_frames: 1000
  num_expl_steps: 500
  batch_size: 16
axes:
  augmentation:
    - none
    - {name: pad_crop, pad: 4}
launcher:
  executor: local
  max_parallel: 2
  device: cpu
