# The introduction's figure "Benefit of DA in visual RL": DrQ-v2 without augmentation vs with its random
# shift (PadCrop, pad 4). The caption names no task; we use the 12 tasks of the main table would duplicate
# dmc.yaml, so this grid runs the four tasks of the paper's training-curve figure (Finger Turn Hard,
# Hopper Hop, Quadruped Run, Walker Run) where the benefit of DA is largest. 1.5M frames, 10 seeds.
study: motivation
description: "Introduction figure: no augmentation vs PadCrop (DrQ-v2)"
base: dmc_defaults
tasks: [finger_turn_hard, hopper_hop, quadruped_run, walker_run]
axes:
  augmentation:
    - none
    - {name: pad_crop, pad: 4}
