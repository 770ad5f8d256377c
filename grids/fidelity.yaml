# Fidelity: does our agent learn as DrQ-v2 does? DrQ-v2 as published (its random shift, PadCrop pad 4, and
# every hyper-parameter of table:DMC) on cartpole_balance, judged against DrQ-v2's published curve for that
# task (facebookresearch/drqv2 curves/, 10 seeds: 835 +- 203 at 40k frames, 985 +- 10 at 60k; imported with
# `study import drqv2-curves`). `study report --study fidelity` draws both curves with their intervals and says
# whether ours falls within the published band at 60k frames (study/reports/artifacts/fidelity.py).
# The paper's evaluation protocol (profiles/dmc_defaults.yaml): 10 episodes every 10k frames, and at frame 0.
# 60k frames: the published curve has settled by then (985 +- 10) and 3 runs of 60k fit one GPU call.
# The 3 runs are packed on one GPU (runs_per_job 3: one job, one process per run); docker/gpu_proof.sh runs
# this grid as it is, and with its --tiny overrides (gpu_proof.py TINY) for CI on CPU.
# Counts: 1 cell x 1 task x 3 seeds = 3 runs.
study: fidelity
description: "Fidelity: DrQ-v2 (PadCrop) on cartpole_balance vs its published curve, 3 seeds x 60k frames"
base: dmc_defaults
tasks: [cartpole_balance]
seeds: 3
train_frames: 60000
augmentation: {name: pad_crop, pad: 4}
launcher:
  executor: local
  device: auto
  max_parallel: 1
  runs_per_job: 3
  timeout_min: 60
  cpus_per_task: 0   # every CPU of the machine, split between the packed runs (the profile sets 8 for Slurm)
