# Finding 1 (figure "The impact of hardness on individual DA effectiveness", appendix
# "Additional Results of Hardness Investigation").
#
# Reading of the caption: "6 distinct individual DA operations, with fixed diversity levels while varying
# their hardness level"; "Strength D" and "Spatial D" abbreviate strength and spatial diversity. The
# controlled operations that make hardness and diversity settable are the appendix's three -HD operations
# (PadResize-HD, CropShift-HD, Translate-HD). The six "operations" are read as each of the three at two fixed
# diversity settings:
#   - fixed strength (no strength diversity) with unlimited spatial diversity (diversity: null), and
#   - fixed strength with a limited spatial diversity D = 4 (Translate-HD allows at most 8 directions).
# Hardness is controlled by the strength H (pixels; appendix: "strength ... total number of cropped rows
# and columns" / "pixels added" / "pixels moved"), at five levels 4, 8, 12, 16, 20 pixels of an 84-pixel
# frame. The paper gives no numeric levels; these span DrQ-v2's PadCrop (8-16 pixels moved) on both sides.
# Budget, tasks, seeds: profiles/rethinking.yaml (5e5 frames, cup_catch/finger_spin/cheetah_run, 10 seeds).
# Counts: 3 ops x 2 diversities x 5 strengths = 30 cells; x 3 tasks x 10 seeds = 900 runs.
study: hardness
description: "Finding 1: three -HD operations x two fixed diversities x five hardness levels"
base: rethinking
axes:
  augmentation.name: [pad_resize_hd, crop_shift_hd, translate_hd]
  augmentation.diversity: [null, 4]
  augmentation.strength: [4, 8, 12, 16, 20]
