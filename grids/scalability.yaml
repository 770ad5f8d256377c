# CycAug's scalability (figure "Expanded DA components integrated by CycAug"):
#   left, more types: CycAug of PadCrop with each other operation (PR, CS, Tr, Ro, Co - fusion.yaml's six);
#   right, more quantities: PC+PR extended by a third operation; the caption names PC+PR+CS.
# Both panels share PC+PR. The paper names no task; we use Quadruped Run (the fusion study's task) with the
# paper's interval for it, 2e5 agent steps. 1.5M frames, 10 seeds: 9 cells x 10 = 90 runs.
study: scalability
description: "CycAug with PadCrop + each other operation, and PC+PR + a third operation"
base: dmc_defaults
tasks: [quadruped_run]
augmentation: {name: cycling, interval_steps: 200000}
axes:
  augmentation.ops:
    - [pad_crop, rand_pr]
    - [pad_crop, crop_shift_hd]
    - [pad_crop, translate_hd]
    - [pad_crop, rotate]
    - [pad_crop, cutout]
    - [pad_crop, rand_pr, crop_shift_hd]
    - [pad_crop, rand_pr, translate_hd]
    - [pad_crop, rand_pr, rotate]
    - [pad_crop, rand_pr, cutout]
