"""DrQ-v2 on the DeepMind Control Suite, with the augmentations of "Learning Better with Less".

`agent` is self-contained: it never imports `study`. Units are explicit in names:
`*_frames` counts environment frames, `*_steps` counts agent steps (frames = steps x action repeat).
"""
