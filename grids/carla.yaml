# Table "CARLA Results" and Figure "CARLA Training": 4 weathers x {no augmentation, PadCrop = DrQ-v2,
# Rand PR, CycAug (PadCrop + Rand PR)} x 5 seeds (section "Evaluation on Autonomous Driving in CARLA",
# appendix "Setup of CARLA Simulator" and table:CARLA). NEVER RUN: every run needs two CARLA servers
# beside it (training and evaluation); docs/carla.md says how to start them. Without them a run fails
# in seconds with `study doctor`'s message.
#   tasks: the four weathers, each a carla.WeatherParameters preset (agent/carla.py, WEATHERS).
#   augmentation: applied to each of the three 84x84 camera views (agent/augment/views.py) with ONE draw per
#     sample shared by the three views, as the authors' code (it folds the views into channels: one shift,
#     one pad split per sample); the same specs as dmc.yaml. For independent views write the wrapper
#     yourself: {name: multi_view, views: 3, independent_views: true, op: {name: rand_pr, strength: [0, 16]}}.
#     CycAug cycles every 2e4 AGENT STEPS ("configure the CycAug cycling interval to be 2 x 10^4 steps";
#     table:CARLA).
#   train_frames 800000: "the maximum number of allowed environment interactions to 2 x 10^5 steps", read as
#     agent steps (the authors' CARLA code trains 201000 env.step calls of frame_skip 4): 2e5 x 4 frames.
#   eval every 40000 frames (1e4 agent steps: 21 points per curve for the figure, 100k and 200k steps among
#     them), 20 episodes: "5 seeds and 20 evaluation runs after 100k and 200k training steps".
#   agent and env: table:CARLA, where it differs from the code's defaults (table:DMC); the rest equal.
#     seed_frames 400: the 100 exploration steps of uniform actions before the first update (DrQ-v2 and
#     the authors' init_steps 100), in frames at action repeat 4.
# Counts: 4 cells x 4 weathers x 5 seeds = 80 runs.
study: carla
description: "CARLA: 4 weathers x {none, PadCrop, Rand PR, CycAug}, one draw per sample for the 3 views, 200k agent steps"
tasks: [carla_default, carla_wet_noon, carla_soft_rain_noon, carla_hard_rain_sunset]
seeds: 5
train_frames: 800000
eval:
  every_frames: 40000
  episodes: 20
env:
  action_repeat: 4                           # table:CARLA
agent:
  replay_capacity: 100000                    # table:CARLA: 10^5
  seed_frames: 400                           # 100 exploration steps x action repeat 4
  num_expl_steps: 100                        # table:CARLA: exploration steps 100
  batch_size: 512                            # table:CARLA
  stddev_schedule: "linear(1.0,0.1,100000)"  # table:CARLA
axes:
  augmentation:
    - none
    - {name: pad_crop, pad: 4}
    - {name: rand_pr, strength: [0, 16]}
    - {name: cycling, ops: [{name: pad_crop, pad: 4}, {name: rand_pr, strength: [0, 16]}], interval_steps: 20000}
launcher:
  # Each run talks to the two servers of its host ($CARLA_HOST, $CARLA_PORT, $CARLA_EVAL_PORT), so runs are
  # launched from inside jobs that started them (docs/carla.md, "A Slurm job with its servers"): one run
  # at a time per job.
  executor: local
  max_parallel: 1
  device: auto
