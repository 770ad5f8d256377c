# Finding 3 (figure "The impact of spatial diversity on individual DA effectiveness", appendix
# "Additional Results of Spatial Diversity Investigation"): "3 individual DA operations at varying levels of
# hardness", loosening the restriction on spatial diversity D at constant hardness.
# D is the number of pre-sampled parameter sets (PadResize-HD, CropShift-HD) or allowed directions out of
# eight (Translate-HD, appendix: "We randomly select D directions from these options"). Levels:
#   PadResize-HD, CropShift-HD: D in 1, 2, 4, 8, unlimited (null)
#   Translate-HD:               D in 1, 2, 4, 8 (8 = every direction = unlimited for this op)
# Hardness levels (strength, pixels): 4, 8, 16 ("varying levels of hardness"; three of the hardness grid's).
# Counts: (2 ops x 5 D + 1 op x 4 D) x 3 strengths = 42 cells; x 3 tasks x 10 seeds = 1260 runs.
study: spatial
description: "Finding 3: -HD operations x spatial diversity D x hardness"
base: rethinking
axes:
  augmentation.name: [pad_resize_hd, crop_shift_hd, translate_hd]
  augmentation.diversity: [1, 2, 4, 8, null]
  augmentation.strength: [4, 8, 16]
exclude:
  - {augmentation.name: translate_hd, augmentation.diversity: null}  # same as D = 8 for Translate-HD
