"""The smallest grid a store-, journal- or console-level test registers: one cartpole task at 32x32 pixels and
action repeat 10, a 1000-frame budget whose seed frames sit just under it (no episode ends before them, so no
update runs: the test pays for no training), no augmentation."""


def tiny_grid(study: str, seeds: str = "[1]", launcher: str = "{executor: simulate}") -> str:
    """The grid's YAML text for ``study`` with ``seeds`` and ``launcher`` written as YAML flow values."""
    return f"""
study: {study}
tasks: [cartpole_balance]
seeds: {seeds}
train_frames: 1000
eval: {{every_frames: 500, episodes: 1}}
env: {{image_size: 32, action_repeat: 10}}
agent: {{seed_frames: 990}}
augmentation: none
launcher: {launcher}
"""


def training_grid(launcher: str = "{executor: local, max_parallel: 1, device: cpu}") -> str:
    """The smallest grid that trains: one run (study ``tiny``, seed 1) of 1,000 frames whose evaluation at frame 0
    is followed by a resume checkpoint and a replay chunk (seed frames 500: updates run after them)."""
    return f"""\
study: tiny
tasks: [cartpole_balance]
seeds: [1]
train_frames: 1000
eval: {{every_frames: 1000, episodes: 1}}
augmentation: none
env: {{action_repeat: 10, image_size: 48}}
agent: {{seed_frames: 500, num_expl_steps: 20, batch_size: 8, hidden_dim: 32, feature_dim: 16, replay_capacity: 150}}
launcher: {launcher}
"""


def decided_after_one_wave_grid(launcher: str) -> str:
    """An adaptive Table 1 study (study ``dmc``: PadCrop, Rand PR, CycAug on cartpole_balance, waves 2/3) whose
    real runs decide one claim after the first wave and leave the other open, whatever the seeds, on any executor
    (``launcher`` a YAML flow value).

    At ``feature_dim: 1`` the encoder's trunk ends in a LayerNorm of one feature, which is 0 for every input, so
    an untrained actor's mean action is exactly 0 whatever it sees: the PadCrop and Rand PR cells (seed frames at
    the budget: no update) hold the cart still and score about 0.75 each, alike seed for seed, and their claim
    (Rand PR over PadCrop) stays UNDECIDED at effect 0. The CycAug cell trains a second episode at learning rate
    1.0, which drives its actor to a saturated constant action that scores about 0.137 for every seed: CycAug
    over PadCrop is CONTRADICTED after two seeds (interval about [-0.97, -0.26] at the per-look level 0.025),
    so the CycAug cell stops and its third seed is skipped; PadCrop and Rand PR get the second wave."""
    return f"""\
study: dmc
tasks: [cartpole_balance]
seeds: 3
train_frames: 1000
eval: {{every_frames: 1000, episodes: 1}}
env: {{action_repeat: 100, image_size: 32, frame_stack: 1}}
agent: {{seed_frames: 990, batch_size: 8, hidden_dim: 32, feature_dim: 1}}
axes:
  augmentation:
    - {{name: pad_crop, pad: 4}}
    - {{name: rand_pr, strength: [20, 20]}}
include:
  - {{augmentation: {{name: cycling, ops: [{{name: pad_crop, pad: 4}}, {{name: rand_pr, strength: [0, 16]}}],
                     interval_steps: 100000}}, agent.lr: 1.0, train_frames: 2000}}
adaptive: {{waves: [2, 3]}}
launcher: {launcher}
"""
