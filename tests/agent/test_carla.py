"""CARLA without a server: the paper's reward and DBC's episode end on recorded vehicle states, the three views,
per-view augmentation, the networks at 84x252, a whole training loop on a recorded simulator, and a run that
fails in seconds with the doctor's line when no server answers. One test needs a live server: it runs when
$CARLA_HOST is set and is skipped, saying so, when it is not."""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from agent import carla, envs
from agent.augment import build
from agent.augment.fusion import MultiView
from agent.augment.views import per_view
from agent.config import AgentConfig, EnvConfig, RunConfig
from agent.errors import ConfigError, EnvironmentSetupError
from agent.networks import Encoder

DRIVE = carla.VehicleState(velocity=(0.0, -20.0, 0.0), height=0.0, on_road=True, highway=(0.0, -1.0), impulse=0.0)
"""A recorded frame: 20 m/s down DBC's highway (heading -90 degrees, -y), no collision."""


# -- the reward -------------------------------------------------------------------------------------------
def test_reward_is_the_papers_formula():
    # 20 m/s along the highway for 0.05 s is 1 m; 3000 N s of impulse costs 0.3; |steer| 0.25 costs 0.25
    assert carla.reward(DRIVE, 0.0) == pytest.approx(1.0)
    crash = dataclasses.replace(DRIVE, impulse=3000.0)
    assert carla.reward(crash, -0.25) == pytest.approx(1.0 - 0.3 - 0.25)
    # only the velocity's projection on the highway counts: (3, 4) on (0.6, 0.8) is 5 m/s
    oblique = dataclasses.replace(DRIVE, velocity=(3.0, 4.0, 9.0), highway=(0.6, 0.8))
    assert carla.reward(oblique, 0.0) == pytest.approx(5.0 * carla.DT)
    backwards = dataclasses.replace(DRIVE, velocity=(0.0, 20.0, 0.0))
    assert carla.reward(backwards, 0.0) == pytest.approx(-1.0)
    # off the road or with no waypoint ahead, DBC counts no progress (the penalties still apply)
    assert carla.reward(dataclasses.replace(DRIVE, on_road=False), 0.5) == pytest.approx(-0.5)
    assert carla.reward(dataclasses.replace(DRIVE, highway=None, impulse=100.0), 0.0) == pytest.approx(-0.01)
    assert (carla.DT, carla.LAMBDA_IMPULSE, carla.LAMBDA_STEER) == (0.05, 1e-4, 1.0)


def test_episode_end_follows_dbc():
    stopped = dataclasses.replace(DRIVE, velocity=(0.01, 0.0, 0.0))
    assert carla.episode_end(DRIVE, 1) is None
    assert carla.episode_end(DRIVE, carla.EPISODE_FRAMES) == "horizon"
    assert carla.episode_end(stopped, 100) == "stuck" and carla.episode_end(stopped, 150) is None
    assert carla.episode_end(stopped, 200) == "stuck"
    jump = dataclasses.replace(DRIVE, velocity=(0.0, -20.0, 2.0))
    assert carla.episode_end(jump, 20) == "carla_bug" and carla.episode_end(jump, 21) is None
    assert carla.episode_end(dataclasses.replace(DRIVE, height=0.7), 3) == "carla_bug"
    assert carla.episode_end(dataclasses.replace(DRIVE, on_road=False), 500) == "off_road"
    assert carla.episode_end(dataclasses.replace(DRIVE, highway=None), 500) == "no_waypoints"
    assert "horizon" not in carla.FAILURES and {"off_road", "stuck"} <= carla.FAILURES


def test_controls_and_camera_images():
    assert carla.controls([0.3, 0.8]) == pytest.approx((0.3, 0.8, 0.0))
    assert carla.controls([-1.5, -0.4]) == pytest.approx((-1.0, 0.0, 0.4))
    raw = np.zeros((2, 3, 4), np.uint8)
    raw[..., 0], raw[..., 1], raw[..., 2], raw[..., 3] = 10, 20, 30, 255  # B, G, R, A
    assert carla.bgra_to_rgb(raw.tobytes(), 2, 3)[0, 0].tolist() == [30, 20, 10]
    views = [np.full((84, 84, 3), v, np.uint8) for v in (1, 2, 3)]
    frame = carla.stitch(views)
    assert frame.shape == (3, 84, 252) and [frame[0, 0, 84 * v] for v in range(3)] == [1, 2, 3]


# -- the environment on a recorded simulator ---------------------------------------------------------------
class Recorded:
    """A :class:`agent.carla.Simulator` replaying a recorded drive: views of the frame number, 20 m/s along
    the highway, steering recorded as applied, and off the road from frame ``off_road_at`` of an episode."""

    def __init__(self, off_road_at: int = 10**9):
        self.off_road_at, self.frame, self.resets, self.steers = off_road_at, 0, 0, []

    def reset(self, rng):
        self.frame, self.resets = 0, self.resets + 1
        rng.choice(carla.LANES)

    def tick(self, steer, throttle, brake):
        self.frame += 1
        self.steers.append(steer)
        views = [np.full((84, 84, 3), (self.frame + v) % 256, np.uint8) for v in range(3)]
        return views, dataclasses.replace(DRIVE, on_road=self.frame < self.off_road_at)

    def close(self):
        pass


def test_the_environment_steps_like_dbc():
    sim = Recorded()
    env = carla.CarlaEnv("carla_wet_noon", 0, EnvConfig(action_repeat=4), simulator=sim)
    assert (env.frame_shape, env.observation_shape, env.action_shape) == ((3, 84, 252), (9, 84, 252), (2,))
    ts = env.reset()
    assert ts.first and ts.observation.shape == (9, 84, 252) and sim.frame == 4  # one step without controls
    ts = env.step(np.array([0.5, 1.0]))
    # the mean of the four frames' rewards (DBC), the steer penalty in each
    assert ts.reward == pytest.approx(1.0 - 0.5) and ts.discount == 1.0 and not ts.last
    assert ts.frame[0, 0, 0] == 8 and ts.frame[0, 0, 84] == 9  # frame 8's views, left to right
    assert np.array_equal(ts.observation[6:], ts.frame)  # the newest frame last in the stack
    steps = 1
    while not ts.last:
        ts = env.step(np.zeros(2))
        steps += 1
    # 1000 frames: 4 at reset, then 249 agent steps of 4; a time limit, not a failure
    assert (steps, env.end_reason, ts.discount, sim.frame) == (249, "horizon", 1.0, 1000)


def test_a_failure_ends_the_step_early_with_discount_zero():
    sim = Recorded(off_road_at=10)
    env = carla.CarlaEnv("carla_default", 0, EnvConfig(action_repeat=4), simulator=sim)
    env.reset()
    assert not env.step(np.zeros(2)).last
    ts = env.step(np.zeros(2))  # frames 9 and 10: the second is off the road
    assert ts.last and ts.discount == 0.0 and env.end_reason == "off_road" and sim.frame == 10
    assert ts.reward == pytest.approx((1.0 + 0.0) / 2)


def test_unknown_carla_task():
    with pytest.raises(ConfigError, match="valid: carla_default"):
        carla.CarlaEnv("carla_fog", 0, simulator=Recorded())


# -- per-view augmentation and the networks at 84x252 --------------------------------------------------------
def test_the_three_views_share_one_draw_per_sample_as_the_authors_code():
    """CycAug_on_CARLA folds the views into channels before Rand PR: one pad split and strength per sample for all
    three cameras. A grid's own multi_view with independent_views draws each view on its own."""
    op = per_view(build({"name": "rand_pr", "strength": [0, 16]}), carla.VIEWS)
    assert isinstance(op, MultiView) and op.views == 3 and not op.independent_views
    g = torch.Generator().manual_seed(0)
    view = torch.randint(0, 256, (8, 9, 84, 84), dtype=torch.uint8)
    x = torch.cat([view, view, view], dim=-1)
    params = op.sample(x.shape, generator=g, device="cpu")
    out = op.apply(x, params)
    assert out.shape == x.shape
    for v in range(3):  # each view is Rand PR of that view, all with the same draw
        assert torch.equal(out[..., 84 * v:84 * (v + 1)], op.op.apply(view, params["views"][0]))
    own = build({"name": "multi_view", "views": 3, "independent_views": True, "op": {"name": "rand_pr"}})
    assert per_view(own, 3) is own  # the grid's choice is kept
    pads = [p["pads"] for p in own.sample(x.shape, generator=g, device="cpu")["views"]]
    assert not (torch.equal(pads[0], pads[1]) and torch.equal(pads[1], pads[2]))  # independent draws
    assert per_view(build("pad_crop"), 1).name == "pad_crop" and per_view(build("none"), 3).name == "none"
    with pytest.raises(ConfigError, match="of 2 views on an environment of 3"):
        per_view(build({"name": "multi_view", "views": 2}), 3)


def test_cycaug_switches_every_2e4_steps_in_every_view():
    op = per_view(build({"name": "cycling", "ops": ["pad_crop", "rand_pr"], "interval_steps": 20_000}), 3)
    for step, active in ((0, "pad_crop"), (19_999, "pad_crop"), (20_000, "rand_pr"), (40_000, "pad_crop")):
        op.set_step(step)
        assert op.active == active


def test_the_encoder_at_84x252_has_the_papers_repr_dim():
    encoder = Encoder((9, 84, 252))
    assert encoder.repr_dim == 32 * 35 * 119  # table:CARLA: "Repr. dim. 32 x 35 x 119"
    assert encoder(torch.zeros(2, 9, 84, 252, dtype=torch.uint8)).shape == (2, 133_280)


class Collect:
    def __init__(self):
        self.evaluations = []

    def evaluation(self, frame, returns, lengths):
        self.evaluations.append((frame, list(returns), list(lengths)))

    def metrics(self, frame, values): ...

    def schedule(self, step, op): ...

    def checkpoint(self, frame, step, path): ...


def test_a_carla_run_trains_end_to_end_on_a_recorded_simulator(monkeypatch):
    """The real training loop on CARLA's environment class: 84x252 views augmented each on its own, and the
    evaluation's episodes one after another on one environment (one world each), not in lockstep."""
    from agent import train

    made = []

    def make(task, seed, config, evaluation=False):
        made.append(evaluation)
        return carla.CarlaEnv(task, seed, config, simulator=Recorded(off_road_at=24))

    monkeypatch.setattr(envs, "make", make)
    # 12 agent steps: two episodes of 5 (the road ends at frame 24), updates at steps 10 and 11
    config = RunConfig(task="carla_default", seed=0, augmentation={"name": "rand_pr", "strength": [0, 16]},
                       train_frames=48, eval_every_frames=48, eval_episodes=2, env=EnvConfig(action_repeat=4),
                       agent=AgentConfig(replay_capacity=100, batch_size=4, hidden_dim=16, feature_dim=4,
                                         seed_frames=40, num_expl_steps=5, update_every_steps=1))
    recorder = Collect()
    summary = train.train(config, recorder)
    assert made == [False, True]  # one training and one evaluation environment
    assert [f for f, *_ in recorder.evaluations] == [0, 48]
    assert all(len(r) == 2 and n == [5, 5] for _, r, n in recorder.evaluations)  # 5 steps to the road's end
    # DrQ-v2's updates ran on 9 x 84 x 252 observations: its trunks take the encoder's 32 x 35 x 119 features
    assert summary.updates == 2 and np.isfinite(summary.final_eval_return)


# -- the server: optional client, configured address, a fast failure without one --------------------------------
def test_importing_agent_needs_no_carla_client():
    code = ("import sys; sys.modules['carla'] = None\n"  # any `import carla` now fails
            "import agent, agent.envs, agent.carla\n"
            "from agent.errors import EnvironmentSetupError\n"
            "try:\n    agent.carla.client_library()\nexcept EnvironmentSetupError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "pip install 'augstudy[carla]'" in out.stdout


def test_the_servers_address_comes_from_the_environment(monkeypatch):
    for var in (carla.HOST_VAR, carla.PORT_VAR, carla.EVAL_PORT_VAR):
        monkeypatch.delenv(var, raising=False)
    assert carla.server_address() == ("localhost", 2000) and carla.server_address(True) == ("localhost", 2002)
    monkeypatch.setenv(carla.HOST_VAR, "node7")
    monkeypatch.setenv(carla.PORT_VAR, "2010")
    assert carla.server_address() == ("node7", 2010) and carla.server_address(True) == ("node7", 2012)
    monkeypatch.setenv(carla.EVAL_PORT_VAR, "3000")
    assert carla.server_address(True) == ("node7", 3000)
    monkeypatch.setenv(carla.PORT_VAR, "twenty")
    with pytest.raises(ConfigError, match=r"\$CARLA_PORT: must be a TCP port, an integer in \[1, 65535\]"):
        carla.server_address()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_run_without_a_server_fails_in_seconds_with_one_line(monkeypatch):
    from agent import train

    monkeypatch.delenv(carla.EVAL_PORT_VAR, raising=False)
    monkeypatch.setenv(carla.HOST_VAR, "127.0.0.1")
    monkeypatch.setenv(carla.PORT_VAR, str(port := _closed_port()))
    config = RunConfig(task="carla_soft_rain_noon", seed=0, augmentation={"name": "pad_crop"},
                       env=EnvConfig(action_repeat=4))
    start = time.perf_counter()
    with pytest.raises(EnvironmentSetupError) as e:
        train.train(config, Collect())
    assert time.perf_counter() - start < 10
    message = str(e.value)
    assert "\n" not in message and message.startswith(f"no CARLA server answers at 127.0.0.1:{port}")
    assert "docs/carla.md" in message and "$CARLA_HOST" in message
    with pytest.raises(EnvironmentSetupError) as again:  # what `study doctor` prints: the same line
        carla.check_servers()
    assert str(again.value) == message


def test_an_open_port_that_is_no_carla_server_fails_in_seconds():
    with socket.socket() as listener:  # accepts connections, never answers
        listener.bind(("127.0.0.1", 0))
        listener.listen(4)
        port = listener.getsockname()[1]
        start = time.perf_counter()
        problem = carla.server_problem("127.0.0.1", port)
    assert time.perf_counter() - start < 10
    try:
        import carla as client  # noqa: F401  (the optional extra)
    except ImportError:
        assert "pip install 'augstudy[carla]'" in problem
    else:
        assert "the port is open, but" in problem


@pytest.mark.skipif(not os.environ.get(carla.HOST_VAR), reason="needs a live CARLA server: set CARLA_HOST (and "
                    "CARLA_PORT, CARLA_EVAL_PORT) to one started as docs/carla.md says; none exists on CI machines")
def test_a_live_server_drives_a_few_steps():
    assert carla.check_servers().startswith("CARLA")
    env = envs.make("carla_default", 0, EnvConfig(action_repeat=4))
    try:
        ts = env.reset()
        assert ts.observation.shape == (9, 84, 252) and ts.observation.dtype == np.uint8
        for _ in range(5):
            ts = env.step(np.array([0.0, 0.5]))
            assert np.isfinite(ts.reward) and ts.frame.shape == (3, 84, 252)
    finally:
        env.close()
