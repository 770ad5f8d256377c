# Opt-in: a "w/o DA (ours)" column for the main table (grids/dmc.yaml), which the paper's Table 1 does not have.
# DrQ-v2 without augmentation on dmc.yaml's 12 tasks, its budget and seeds (profiles/dmc_defaults.yaml), so
# each run is the same run (same resolved config, same id) a dmc-style grid would hold: the 40 on finger_turn_hard,
# hopper_hop, quadruped_run and walker_run are the motivation grid's, trained once for both. The table
# "DM Control Results" draws the column when the database holds these runs (its study, dmc_without_da, is one
# it reads besides dmc); without them the table is the paper's columns only.
# Cost: 120 runs x 1.5M frames, about 1,250 GPU-hours at 40 frames/s (about 830 beyond the motivation grid's).
# Counts: 1 cell x 12 tasks x 10 seeds = 120 runs.
study: dmc_without_da
description: "Opt-in w/o DA column of the main table: 12 DMC tasks, no augmentation"
base: dmc_defaults
tasks: [acrobot_swingup, cartpole_swingup_sparse, cheetah_run, finger_turn_easy, finger_turn_hard, hopper_hop,
        quadruped_run, quadruped_walk, reach_duplo, reacher_easy, reacher_hard, walker_run]
augmentation: none
