# Finding 1 (figure "The impact of hardness on individual DA effectiveness", appendix
# "Additional Results of Hardness Investigation").
#
# Reading of the paper: the main caption shows "the IQM scores of 6 distinct individual DA operations, with
# fixed diversity levels while varying their hardness level", labelled with "Strength D" and "Spatial D"
# (strength and spatial diversity); the appendix figures show, per task, "three individual DA operations"
# in six rows of training curves and final performance. The controlled operations that make hardness and
# diversity settable are the appendix's three -HD operations (PadResize-HD, CropShift-HD, Translate-HD), so the
# six operations are each of the three at two fixed diversity settings, with no strength diversity:
#   - unlimited spatial diversity (diversity: null, "Spatial D = inf"), and
#   - a limited spatial diversity D = 4 (Translate-HD allows at most 8 directions).
# Hardness is controlled by the strength H (pixels; appendix: "strength ... total number of cropped rows
# and columns" / "pixels added" / "pixels moved"), at five levels 4, 8, 12, 16, 20 pixels of an 84-pixel
# frame. The paper gives no numeric levels; these span DrQ-v2's PadCrop (8-16 pixels moved) on both sides.
# "The gray line denotes the performance without DA": the w/o DA cell, same tasks, budget and seeds.
# The figures: `Hardness` (2 x 3 panels: the six operations, IQM vs strength, gray line w/o DA) and
# `fig:hardness_cup/_finger/_cheetah` (six rows: curves per strength, final return vs strength).
# Budget, tasks, seeds: profiles/rethinking.yaml (5e5 frames, cup_catch/finger_spin/cheetah_run, 10 seeds).
# Counts: 3 ops x 2 diversities x 5 strengths + w/o DA = 31 cells; x 3 tasks x 10 seeds = 930 runs.
study: hardness
description: "Finding 1: three -HD operations x two fixed diversities x five hardness levels, and w/o DA"
base: rethinking
axes:
  augmentation.name: [pad_resize_hd, crop_shift_hd, translate_hd]
  augmentation.diversity: [null, 4]
  augmentation.strength: [4, 8, 12, 16, 20]
include:
  - {augmentation: none}
