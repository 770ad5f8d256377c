# Finding 2 (figure "The impact of strength diversity on individual DA effectiveness"): "five gradual ranges
# of strength with a fixed mean hardness level. During training, the specific strength applied to different
# batches is randomly sampled from the given range."
# Three operations: the three -HD operations (their strength is a pixel count, so one set of ranges fits
# all three). Mean strength 8 pixels, ranges [8,8], [6,10], [4,12], [2,14], [0,16] (the widest equals Rand PR's
# [0, 16]). Spatial diversity is held fixed ("maintaining spatial diversity"): unlimited (diversity: null),
# drawing the strength once per batch as the caption says.
# Counts: 3 ops x 5 ranges = 15 cells; x 3 tasks x 10 seeds = 450 runs.
study: strength
description: "Finding 2: three -HD operations x five strength ranges of mean 8 pixels"
base: rethinking
axes:
  augmentation.name: [pad_resize_hd, crop_shift_hd, translate_hd]
  augmentation.strength: [[8, 8], [6, 10], [4, 12], [2, 14], [0, 16]]
