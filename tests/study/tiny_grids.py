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
