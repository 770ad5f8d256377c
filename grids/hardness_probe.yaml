# Hardness as the paper defines it: Hardness = R(pi, M) / R(pi, M_aug) (section "Hardness"), measured where
# an agent learns without augmentation: "We train 10 agents without DA in the Cartpole Balance task and
# evaluate their performance on augmented observations" (figure "PadResize", right), and the appendix's
# "Relationship between Hardness and Strength of DA" (three operations, hardness vs strength).
# Two kinds of jobs: the 10 training runs below (no augmentation, the rethinking budget of 5e5 frames), then
# one probe job per trained run evaluating its final policy under every augmentation of `probe`
# (episodes each); the ratio divides the clean return by the augmented one.
# Probe augmentations:
#   PadCrop pad 4 vs PadResize strength 16 ("For fairness, we set pad=4 in PadCrop and strength=16 in PadResize");
#   the three -HD operations at strengths 0..20 step 4 (hardness vs strength), unlimited spatial diversity.
# Counts: 1 cell x 1 task x 10 seeds = 10 training runs; 2 + 3 x 6 = 20 probe augmentations per run.
study: hardness_probe
description: "Hardness R(pi,M)/R(pi,M_aug) of trained no-augmentation policies on cartpole_balance"
base: rethinking
tasks: [cartpole_balance]
augmentation: none
probe:
  episodes: 10
  axes:
    augmentation.name: [pad_resize_hd, crop_shift_hd, translate_hd]
    augmentation.strength: [0, 4, 8, 12, 16, 20]
  include:
    - {augmentation: {name: pad_crop, pad: 4}}
    - {augmentation: {name: rand_pr, strength: 16}}
