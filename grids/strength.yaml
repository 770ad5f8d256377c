# Finding 2 (figure "The impact of strength diversity on individual DA effectiveness", appendix
# "Additional Results of Strength Diversity Investigation", fig:strength_diversity): "five gradual ranges of
# strength with a fixed mean hardness level. During training, the specific strength applied to different
# batches is randomly sampled from the given range."
# Three operations: the three -HD operations (their strength is a pixel count, so one set of ranges fits
# all three). Mean strength 8 pixels, ranges [8,8], [6,10], [4,12], [2,14], [0,16] (the widest equals Rand PR's
# [0, 16]), the strength drawn once per batch as the caption says.
#
# Reading of the paper: spatial diversity is held fixed along each curve ("maintaining spatial diversity"), at
# the two levels of the hardness grid, so that Finding 2's qualifier can be tested: "Insufficient strength
# diversity fails to meet the randomness demand of RL training, particularly when the individual DA's spatial
# diversity is constrained." The appendix figure has 12 panels in 6 rows of 2, the layout of the six-operation
# hardness figures: the three -HD ops x Spatial D in {inf (diversity: null), 4}, each row its training curves
# and its final performance over the five ranges. At D = 4 every strength of a range has its own 4 pre-sampled
# parameter sets (drawn per run from the run's seed: docs/augmentations.md).
# "The gray line" w/o DA: the hardness grid's cell, the same runs (same tasks, budget and seeds: one run id).
# The figures: `Strength Diversity` (3 panels, one per op, both D levels, gray line w/o DA) and
# `fig:strength_diversity` (six rows op x D: curves per range over the three tasks, final IQM vs range).
# Budget, tasks, seeds: profiles/rethinking.yaml (5e5 frames, cup_catch/finger_spin/cheetah_run, 10 seeds).
# Counts: 3 ops x 2 diversities x 5 ranges + w/o DA = 31 cells; x 3 tasks x 10 seeds = 930 runs
# (30 of them, w/o DA, shared with hardness.yaml).
study: strength
description: "Finding 2: three -HD operations x two spatial diversities x five strength ranges of mean 8, and w/o DA"
base: rethinking
axes:
  augmentation.name: [pad_resize_hd, crop_shift_hd, translate_hd]
  augmentation.diversity: [null, 4]
  augmentation.strength: [[8, 8], [6, 10], [4, 12], [2, 14], [0, 16]]
include:
  - {augmentation: none}
