# Training stability (figure "Comparison of Q Variance and Q-Target Variance ... with CycAug and other
# multi-type DA fusion schemes"): PadCrop + Rand PR fused by cycling (CycAug), composing, sampling, mixing.
# The variance is "assessed through 4 forward passes, employing random data augmentation on identical
# observations" (SVEA's method); the agent logs it every stability_every_updates updates (1000 updates
# = 2000 agent steps = 4000 frames).
# The paper names no task for this figure; we use Quadruped Run, the fusion study's task, with its cycling
# interval of 2e5 agent steps. 1.5M frames, 10 seeds: 4 cells x 10 = 40 runs.
study: stability
description: "Q variance and Q-target variance of CycAug vs composing, sampling, mixing (PC+PR)"
base: dmc_defaults
tasks: [quadruped_run]
stability_every_updates: 1000
axes:
  augmentation.name: [cycling, composing, sampling, mixing]
  augmentation.ops: [[pad_crop, rand_pr]]
per_task:
  quadruped_run: {augmentation.interval_steps: 200000}
