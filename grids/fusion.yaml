# Finding 4 (figure "The impact of combining two distinct DA operations using three widely employed fusion
# schemes", appendix table of fusion results on Quadruped Run, ../shared/paper/table_fusion_quadruped_run.csv).
# Six operations, abbreviated as in the table: PC PadCrop (pad 4), PR Rand PR ([0, 16]), CS CropShift, Tr
# Translate, Ro Rotate, Co. "Co" is not spelled out in the paper; we read it as Cutout (Color jitter
# would be "CJ"). CS and Tr are the -HD operations at unlimited spatial diversity and default strength 8.
# All 15 pairs x {composing, sampling, mixing} = 45 cells, plus the six operations alone = 51 cells.
# Quadruped Run, 1.5M frames ("after 1.5 x 10^6 interactions"), 10 seeds: 510 runs.
study: fusion
description: "Finding 4: 15 pairs of six operations x three fusion schemes, plus the six singles"
base: dmc_defaults
tasks: [quadruped_run]
axes:
  augmentation.name: [composing, sampling, mixing]
  augmentation.ops:
    - [pad_crop, rand_pr]
    - [pad_crop, crop_shift_hd]
    - [pad_crop, translate_hd]
    - [pad_crop, rotate]
    - [pad_crop, cutout]
    - [rand_pr, crop_shift_hd]
    - [rand_pr, translate_hd]
    - [rand_pr, rotate]
    - [rand_pr, cutout]
    - [crop_shift_hd, translate_hd]
    - [crop_shift_hd, rotate]
    - [crop_shift_hd, cutout]
    - [translate_hd, rotate]
    - [translate_hd, cutout]
    - [rotate, cutout]
include:
  - {augmentation: pad_crop}
  - {augmentation: rand_pr}
  - {augmentation: crop_shift_hd}
  - {augmentation: translate_hd}
  - {augmentation: rotate}
  - {augmentation: cutout}
