# The rethinking section's setting (Findings 1-3: hardness, strength diversity, spatial diversity).
#
# Budget. The hardness figure's caption: "The maximum environment interactions is limited to 5 x 10^5 steps
# (consistently throughout this section)". Reading: 5e5 ENVIRONMENT FRAMES (= 2.5e5 agent steps at action
# repeat 2). Reasons: (1) the paper counts "interactions" in frames elsewhere - the fusion figure's
# "after 1.5 x 10^6 interactions" is the 1.5M-frame budget of the main table; (2) when the paper means agent
# steps it says so and converts ("10^5 steps, i.e. 2 x 10^5 frames with 2 action repeat"); (3) the three
# tasks are ones DrQ-v2 learns well within 5e5 frames (cup_catch and finger_spin are DrQ-v2's "easy" tasks,
# cheetah_run a "medium" one; each run gets DrQ-v2's per-task exploration schedule: agent/config.py).
# One value is kept: train_frames 500000 (frames).
#
# Tasks: the appendix's per-task figures (Cup Catch, Finger Spin, Cheetah Run). Everything else: table:DMC.
train_frames: 500000
eval:
  every_frames: 10000
  episodes: 10
seeds: 10
tasks: [cup_catch, finger_spin, cheetah_run]
launcher:
  executor: slurm
  device: auto
  timeout_min: 720
  cpus_per_task: 8
  mem_gb: 32
  gpus_per_node: 1
