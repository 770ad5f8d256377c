# The paper's DMC evaluation setting (section "Evaluation on DeepMind Control Suite", appendix table:DMC).
# The agent's hyper-parameters are the code defaults (agent/config.py = table:DMC), so none is repeated here;
# every run also gets DrQ-v2's per-task settings (exploration schedule by difficulty, walker nstep 1 and
# batch 512, quadruped_run replay 1e5, humanoid lr 8e-5 and feature_dim 100: agent.config.task_defaults).
#   train_frames 1.5e6: "we limit the maximum number of training frames to 1.5 x 10^6" (environment frames).
#   eval every 10k frames, 10 episodes: "10 random seeds and 10 evaluation runs" (DrQ-v2's eval cadence).
#   seeds 10: every figure and table of the paper reports 10 seeds (CARLA: 5; not in this study).
train_frames: 1500000
eval:
  every_frames: 10000
  episodes: 10
seeds: 10
launcher:
  executor: slurm
  device: auto
  # One DrQ-v2 run per GPU; 1.5M frames take about 10 h at ~40 frames/s, so a 24 h job fits one run
  # with margin; longer runs requeue themselves on the time limit and resume from their checkpoint.
  timeout_min: 1440
  cpus_per_task: 8
  mem_gb: 48          # the replay holds up to 1e6 frames of 3x84x84 bytes (~21 GB) plus the process
  gpus_per_node: 1
  array_parallelism: 256
