# The main table ("Evaluation of Sample Efficiency on the DeepMind Control Suite") and the training curves:
# the 12 tasks x {PadCrop = DrQ-v2, Rand PR, CycAug (PadCrop + Rand PR)}: the paper's own columns (its other
# columns, SAC ... A-LIX, are the A-LIX report's numbers, printed beside ours).
# No w/o DA column: the paper's Table 1 has none. It is an opt-in, grids/dmc_without_da.yaml (120 runs, 40 of
# them the motivation grid's; about 830 GPU-hours for the other 80 at 40 frames/s): Table 1 draws a
# "w/o DA (ours)" column when the database holds those runs.
# 1.5M frames, 10 seeds x 10 evaluation episodes (profiles/dmc_defaults.yaml).
# CycAug's cycling interval: 1e5 AGENT STEPS ("10^5 steps, i.e, 2 x 10^5 frames with 2 action repeat"),
# 2e5 agent steps for quadruped_walk, quadruped_run and hopper_hop (appendix "Hyper-parameters").
# The per-task overrides set augmentation.interval_steps only on cells whose operation has that
# parameter (cycling); the other cells of those tasks are unchanged.
# Counts: 3 cells x 12 tasks x 10 seeds = 360 runs.
study: dmc
description: "Main table: 12 DMC tasks x {PadCrop, Rand PR, CycAug}"
base: dmc_defaults
tasks: [acrobot_swingup, cartpole_swingup_sparse, cheetah_run, finger_turn_easy, finger_turn_hard, hopper_hop,
        quadruped_run, quadruped_walk, reach_duplo, reacher_easy, reacher_hard, walker_run]
axes:
  augmentation:
    - {name: pad_crop, pad: 4}
    - {name: rand_pr, strength: [0, 16]}
    - {name: cycling, ops: [{name: pad_crop, pad: 4}, {name: rand_pr, strength: [0, 16]}], interval_steps: 100000}
per_task:
  quadruped_walk: {augmentation.interval_steps: 200000}
  quadruped_run: {augmentation.interval_steps: 200000}
  hopper_hop: {augmentation.interval_steps: 200000}
