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
