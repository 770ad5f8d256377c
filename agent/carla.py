"""CARLA as a pixel MDP: the paper's appendix "Setup of CARLA Simulator", which adapts DBC's highway task
(Zhang et al., "Learning Invariant Representations for Reinforcement Learning without Reconstruction",
CARLA_0.9.6/PythonAPI/carla/agents/navigation/carla_env.py in facebookresearch/deep_bisim4control).

NEVER RUN AGAINST A CARLA SERVER in this project (none can be obtained on its machines): the pure parts
below (reward, episode end, views, controls) are tested on recorded vehicle states; :mod:`agent.carla_world`,
the adapter to a live server, is written to CARLA 0.9.16's Python API and is untested. docs/carla.md says
how to start a server and what was checked.

The ``carla`` client is the optional extra ``augstudy[carla]``; it is imported only inside this module's
functions, so ``import agent`` never needs it. Where the paper gives a value it is the authority; where it
is silent the value is DBC's (or the CycAug authors' CARLA code, Guozheng-Ma/CycAug), and says so.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
from collections import deque
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from agent.config import EnvConfig
from agent.errors import ConfigError, EnvironmentSetupError, UnknownKeyError
from agent.timestep import TimeStep

# -- the task (paper appendix "Setup of CARLA Simulator" unless said otherwise) ---------------------------
WEATHERS = {"carla_default": "Default", "carla_wet_noon": "WetNoon", "carla_soft_rain_noon": "SoftRainNoon",
            "carla_hard_rain_sunset": "HardRainSunset"}
"""Task name -> the paper's weather, in its table's order; each is the ``carla.WeatherParameters`` preset of
that name (the paper prints the presets' names)."""
DT = 0.05
"""Seconds per simulator frame: the paper's time discretisation Delta t (DBC: synchronous mode at 20 fps)."""
LAMBDA_IMPULSE = 1e-4
"""The paper's lambda_i: weight of the collision impulse (N s) in the reward."""
LAMBDA_STEER = 1.0
"""The paper's lambda_s: weight of |steer| in the reward."""
CAMERA_YAWS = (-60.0, 0.0, 60.0)
"""Three roof cameras of 60 degrees each (paper), side by side: left, centre, right, as DBC stitches them."""
CAMERA_FOV = 60.0
VIEWS = len(CAMERA_YAWS)
"""Square views side by side in one observation: 84 x 252 = three 84 x 84 views (paper)."""
ACTION_SHAPE = (2,)
"""Steering and throttle/brake, each in [-1, 1]."""
CAMERA_XZ = (1.6, 1.7)
"""Camera position on the ego vehicle, metres forward and up (DBC's value)."""
EPISODE_FRAMES = 1000
"""Simulator frames per episode at most: DBC's ``max_episode_steps=1000``, which the CycAug authors' CARLA
``train.py`` keeps; DBC counts it in simulator frames, so an episode is 250 agent steps at action repeat 4."""
GLITCH_FRAMES, GLITCH_VZ, GLITCH_Z = 20, 1.0, 0.5
"""DBC ends an episode as a simulator glitch when, in its first 20 frames, the ego's vertical velocity
exceeds 1 m/s or its height 0.5 m (DBC's values)."""
STUCK_SPEED, STUCK_EVERY = 0.02, 100
"""DBC ends an episode as stuck when the ego's speed is below 0.02 m/s at a multiple of 100 frames (DBC's)."""
GOAL_AHEAD, HEADING_AHEAD = 5.0, 0.1
"""The highway direction: from the waypoint 5 m ahead of the ego to the one 0.1 m past it (DBC's values)."""
TOWN, EGO_BLUEPRINT, OTHER_VEHICLES = "Town04", "vehicle.audi.a2", 10
"""DBC's map (its highway loop), ego car and number of autopilot cars."""
LANES, LANE_WIDTH, LANE_X0, SPAWN_Y, OTHER_Y = (1, 2, 3, 4), 3.5, 1.5, 0.0, 40.0
"""Start poses (DBC's, for Town04 of CARLA 0.9.6/0.9.8): lane l at x = 1.5 + 3.5 l, heading -90 degrees; the
ego at y = 0, other cars at y uniform in [-40, 40]."""
FAILURES = frozenset({"off_road", "no_waypoints", "carla_bug", "stuck"})
"""Episode ends that are terminal (discount 0). The horizon is a time limit (discount 1): DBC's stated
intent ("allow infinite bootstrap"), though its code compares agent steps with the frame horizon and so
in practice bootstraps from no end (noted in docs/carla.md)."""

# -- the server ------------------------------------------------------------------------------------------
CLIENT_VERSION = "0.9.16"
"""The client pinned by the ``carla`` extra (pyproject.toml); the server must be the same version."""
HOST_VAR, PORT_VAR, EVAL_PORT_VAR = "CARLA_HOST", "CARLA_PORT", "CARLA_EVAL_PORT"
DEFAULT_HOST, DEFAULT_PORT = "localhost", 2000
"""CARLA's own default RPC port (the server also takes port + 1 for its sensor stream)."""
EVAL_PORT_OFFSET = 2
"""Evaluation episodes run on a second server at port + 2 (DBC's and the CycAug authors' layout): an
evaluation falls in the middle of a training episode, whose world must be left as it is."""
TM_PORT_OFFSET = 6000
"""Each server's traffic manager listens at its port + 6000 (8000 for 2000, CARLA's default), so that two
servers on one host do not share one."""
CONNECT_TIMEOUT_S, CLIENT_TIMEOUT_S, LOAD_TIMEOUT_S, TICK_TIMEOUT_S = 2.0, 5.0, 60.0, 2.0
"""TCP probe and version query (ours: a missing server fails a run in seconds), RPC calls (DBC's
``client.set_timeout(5.0)``), loading the map (ours), sensor data per frame (DBC's ``tick(timeout=2.0)``)."""
SERVER_DOC = "docs/carla.md"


@dataclasses.dataclass(frozen=True)
class VehicleState:
    """What one simulator frame says about the ego vehicle: all that the reward and the episode's end read."""

    velocity: tuple[float, float, float]
    """World-frame velocity, m/s."""
    height: float
    """Height of the ego's location, m."""
    on_road: bool
    """A waypoint lies under the ego (DBC: ``get_waypoint(project_to_road=False)`` is not None)."""
    highway: tuple[float, float] | None
    """Unit vector of the highway direction near the ego (xy); None where no waypoint lies ahead."""
    impulse: float
    """Collision impulse during the frame, N s: the sum of the norms of the collision events' normal impulses."""


def weather(task: str) -> str:
    """The paper's weather of the CARLA task ``task``; an UnknownKeyError listing the tasks otherwise."""
    if task not in WEATHERS:
        raise UnknownKeyError("task", task, WEATHERS)
    return WEATHERS[task]


def progress(state: VehicleState) -> float:
    """Metres driven along the highway in the frame: ``v_ego . u_highway * dt``; 0 off the road or with no
    waypoint ahead (DBC sets the projected speed to 0 there)."""
    if not state.on_road or state.highway is None:
        return 0.0
    vx, vy, _ = state.velocity
    return (vx * state.highway[0] + vy * state.highway[1]) * DT


def reward(state: VehicleState, steer: float) -> float:
    """The paper's ``r_t = v_ego . u_highway * dt - lambda_i * impulse - lambda_s * |steer|`` for one frame."""
    return progress(state) - LAMBDA_IMPULSE * state.impulse - LAMBDA_STEER * abs(steer)


def episode_end(state: VehicleState, frame: int) -> str | None:
    """Why the episode ends after its ``frame``-th simulator frame (1 for the first), or None; DBC's checks
    in its order: off the road, no waypoint ahead, a simulator glitch early on, then the horizon, then stuck."""
    if not state.on_road:
        return "off_road"
    if state.highway is None:
        return "no_waypoints"
    if frame <= GLITCH_FRAMES and (state.velocity[2] > GLITCH_VZ or state.height > GLITCH_Z):
        return "carla_bug"
    if frame >= EPISODE_FRAMES:
        return "horizon"
    if math.hypot(state.velocity[0], state.velocity[1]) < STUCK_SPEED and frame % STUCK_EVERY == 0:
        return "stuck"
    return None


def controls(action: Sequence[float]) -> tuple[float, float, float]:
    """DBC's two-dimensional action in [-1, 1] as (steer, throttle, brake): ``[steer, throttle_brake]``,
    throttle for a positive second component, brake for a negative one."""
    steer, gas = (float(np.clip(a, -1.0, 1.0)) for a in action)
    return steer, max(gas, 0.0), max(-gas, 0.0)


def stitch(views: Sequence[np.ndarray]) -> np.ndarray:
    """Views ``(H, H, 3)`` RGB, left to right, as one frame ``(3, H, V*H)`` (DBC: 84 x 252 for three)."""
    return np.ascontiguousarray(np.concatenate(list(views), axis=1).transpose(2, 0, 1))


def bgra_to_rgb(raw: bytes | np.ndarray, height: int, width: int) -> np.ndarray:
    """A CARLA camera image's raw BGRA bytes as ``(H, W, 3)`` RGB uint8."""
    return np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 4)[:, :, 2::-1]


# -- where the servers are, and whether they answer ---------------------------------------------------------
def server_address(evaluation: bool = False) -> tuple[str, int]:
    """The (host, port) of the training server, or the evaluation server: $CARLA_HOST (localhost),
    $CARLA_PORT (2000) and $CARLA_EVAL_PORT ($CARLA_PORT + 2). Not part of a run's configuration: where a
    server runs does not change what a run is."""
    host = os.environ.get(HOST_VAR) or DEFAULT_HOST
    port = _port(PORT_VAR, DEFAULT_PORT)
    return host, _port(EVAL_PORT_VAR, port + EVAL_PORT_OFFSET) if evaluation else port


def _port(var: str, default: int) -> int:
    value = os.environ.get(var)
    if not value:
        return default
    if not value.isdigit() or not 1 <= int(value) <= 65535:
        raise ConfigError(f"${var}: must be a TCP port, an integer in [1, 65535]; got {value!r}")
    return int(value)


def server_problem(host: str, port: int) -> str | None:
    """Why no usable CARLA server answers at ``host:port`` (one line, with what to do), or None.

    A plain TCP connect first (refused or silent: known within CONNECT_TIMEOUT_S), then the client's
    version query with a timeout; a server of another version than the client is a problem too."""
    where = f"{host}:{port}"
    start = (f"start one next to the runs ({SERVER_DOC}: `docker run --gpus all --net=host "
             f"carlasim/carla:{CLIENT_VERSION} ./CarlaUE4.sh -RenderOffScreen -carla-rpc-port={port}`) "
             f"or point ${HOST_VAR}/${PORT_VAR}/${EVAL_PORT_VAR} at one")
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as e:
        reason = "timed out" if isinstance(e, socket.timeout) else (e.strerror or type(e).__name__)
        return f"no CARLA server answers at {where} ({reason}): {start}"
    try:
        carla = client_library()
    except EnvironmentSetupError as e:
        return f"something listens at {where}, but {e}"
    try:
        client = carla.Client(host, port, 1)
        client.set_timeout(CONNECT_TIMEOUT_S)
        version = client.get_server_version()
    except RuntimeError as e:
        return f"no CARLA server answers at {where} (the port is open, but {str(e).splitlines()[0]}): {start}"
    if version != client.get_client_version():
        return (f"the CARLA server at {where} is {version}, the client {client.get_client_version()}: "
                f"run a {client.get_client_version()} server ({SERVER_DOC})")
    return None


def check_servers() -> str:
    """Both servers a CARLA run uses answer: a line naming them and their version; else EnvironmentSetupError
    with :func:`server_problem`'s message (``study doctor`` prints the same)."""
    where = []
    for evaluation in (False, True):
        host, port = server_address(evaluation)
        problem = server_problem(host, port)
        if problem:
            raise EnvironmentSetupError(problem)
        where.append(f"{host}:{port}")
    return f"CARLA {CLIENT_VERSION} answers at {where[0]} (training) and {where[1]} (evaluation)"


def client_library():
    """The optional ``carla`` client module, or an EnvironmentSetupError saying how to install it."""
    try:
        import carla
    except ImportError:
        raise EnvironmentSetupError("the CARLA client is not installed: pip install 'augstudy[carla]' "
                                    f"(carla=={CLIENT_VERSION}, the server's version)") from None
    return carla


# -- the environment -------------------------------------------------------------------------------------------
class Simulator(Protocol):
    """One ego vehicle in one world, a frame at a time (:class:`agent.carla_world.CarlaWorld`, or a recording in
    tests)."""

    def reset(self, rng: np.random.RandomState) -> None:
        """A new episode: the ego at a start lane drawn from ``rng``, the other cars anew."""

    def tick(self, steer: float, throttle: float, brake: float) -> tuple[list[np.ndarray], VehicleState]:
        """Apply the controls, advance one frame: the views (left to right, ``(H, H, 3)`` RGB) and the ego's state."""

    def close(self) -> None: ...


class CarlaEnv:
    """A CARLA weather as a pixel MDP with the interface of :class:`agent.envs.PixelEnv`.

    Each agent step repeats its action ``action_repeat`` simulator frames and its reward is the mean of their
    rewards (DBC's ``np.mean(rewards)``: the paper is silent; its returns, about 250 over 250 agent steps, fit
    a mean, not a sum). Observations stack ``frame_stack`` frames of ``(3, H, 3H)``.
    """

    views = VIEWS
    """Square views side by side: the augmentation draws once per sample for all of them (agent.augment.per_view)."""
    lockstep_evaluation = False
    """Evaluation episodes run one after another on one environment: each needs a world of its own."""

    def __init__(self, task: str, seed: int, config: EnvConfig = EnvConfig(), *, simulator: Simulator):
        weather(task)
        self.task, self.config = task, config
        self._rng = np.random.RandomState(seed)
        size = config.image_size
        self.action_shape: tuple[int, ...] = ACTION_SHAPE
        self.frame_shape = (3, size, VIEWS * size)
        self.observation_shape = (3 * config.frame_stack, size, VIEWS * size)
        self._frames: deque[np.ndarray] = deque(maxlen=config.frame_stack)
        self._frame = 0
        self.end_reason: str | None = None
        """Why the last episode ended (see :func:`episode_end`), None while it runs."""
        self._sim = simulator

    def random_state(self) -> tuple:
        return self._rng.get_state()

    def set_random_state(self, state: tuple) -> None:
        self._rng.set_state(state)

    def reset(self) -> TimeStep:
        self.episode_random_state = self.random_state()
        self._sim.reset(self._rng)
        self._frame, self.end_reason = 0, None
        # DBC's reset takes its first observation after one agent step without controls, reward discarded.
        views = None
        for _ in range(self.config.action_repeat):
            views, _state = self._sim.tick(0.0, 0.0, 0.0)
            self._frame += 1
        frame = stitch(views)
        self._frames.clear()
        self._frames.extend([frame] * self.config.frame_stack)
        return TimeStep(frame, self._stack(), 0.0, 1.0, first=True, last=False)

    def step(self, action: np.ndarray) -> TimeStep:
        steer, throttle, brake = controls(action)
        rewards = []
        for _ in range(self.config.action_repeat):
            views, state = self._sim.tick(steer, throttle, brake)
            self._frame += 1
            rewards.append(reward(state, steer))
            self.end_reason = episode_end(state, self._frame)
            if self.end_reason:
                break
        frame = stitch(views)
        self._frames.append(frame)
        discount = 0.0 if self.end_reason in FAILURES else 1.0
        return TimeStep(frame, self._stack(), float(np.mean(rewards)), discount, first=False,
                        last=self.end_reason is not None)

    def _stack(self) -> np.ndarray:
        return np.concatenate(list(self._frames), axis=0)

    def close(self) -> None:
        self._sim.close()
