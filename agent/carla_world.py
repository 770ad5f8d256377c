"""The live-server :class:`agent.carla.Simulator` (:class:`CarlaWorld`) and the environment built on it.

UNTESTED, like all that talks to a server: no CARLA server can be obtained on this project's machines (see
:mod:`agent.carla`, whose task constants this adapter applies, and docs/carla.md).
"""

from __future__ import annotations

import math
import queue

import numpy as np

from agent.carla import (
    CAMERA_FOV,
    CAMERA_XZ,
    CAMERA_YAWS,
    CLIENT_TIMEOUT_S,
    DT,
    EGO_BLUEPRINT,
    GOAL_AHEAD,
    HEADING_AHEAD,
    LANE_WIDTH,
    LANE_X0,
    LANES,
    LOAD_TIMEOUT_S,
    OTHER_VEHICLES,
    OTHER_Y,
    SPAWN_Y,
    TICK_TIMEOUT_S,
    TM_PORT_OFFSET,
    TOWN,
    CarlaEnv,
    VehicleState,
    bgra_to_rgb,
    client_library,
    server_address,
    server_problem,
    weather,
)
from agent.config import EnvConfig
from agent.errors import EnvironmentSetupError


def connect(task: str, seed: int, config: EnvConfig = EnvConfig(), evaluation: bool = False) -> CarlaEnv:
    """The environment of the CARLA task ``task`` on the training server, or with ``evaluation`` the
    evaluation server (:func:`agent.carla.server_address`)."""
    world = CarlaWorld(weather(task), config.image_size, *server_address(evaluation), seed=seed)
    return CarlaEnv(task, seed, config, simulator=world)


class CarlaWorld:
    """The live-server :class:`Simulator`: DBC's world (Town04, synchronous at 1/DT fps, three roof cameras, a
    collision sensor, autopilot traffic) on CARLA 0.9.16's API. UNTESTED: no server was available."""

    def __init__(self, weather: str, size: int, host: str, port: int, seed: int):
        problem = server_problem(host, port)  # fail in seconds, with the doctor's line, rather than hang
        if problem:
            raise EnvironmentSetupError(problem)
        carla = self._carla = client_library()
        self.size, self._actors, self._others = size, [], []
        self.client = carla.Client(host, port)
        self.client.set_timeout(LOAD_TIMEOUT_S)
        world = self.client.get_world()
        if world.get_map().name.split("/")[-1] != TOWN:
            world = self.client.load_world(TOWN)
        self.client.set_timeout(CLIENT_TIMEOUT_S)
        self.world, self.map = world, world.get_map()
        settings = world.get_settings()
        settings.synchronous_mode, settings.fixed_delta_seconds = True, DT
        world.apply_settings(settings)
        self.tm_port = port + TM_PORT_OFFSET
        tm = self.client.get_trafficmanager(self.tm_port)
        tm.set_synchronous_mode(True)
        tm.set_random_device_seed(seed)
        world.set_weather(getattr(carla.WeatherParameters, weather))
        for actor in [*world.get_actors().filter("*vehicle*"), *world.get_actors().filter("*sensor*")]:
            actor.destroy()  # DBC: leftovers of an earlier client
        library = world.get_blueprint_library()
        self.ego = world.spawn_actor(library.find(EGO_BLUEPRINT), self._pose(LANES[0], SPAWN_Y))
        camera = library.find("sensor.camera.rgb")
        for key, value in (("image_size_x", size), ("image_size_y", size), ("fov", CAMERA_FOV)):
            camera.set_attribute(key, str(value))
        at = carla.Location(x=CAMERA_XZ[0], z=CAMERA_XZ[1])
        self.cameras = [world.spawn_actor(camera, carla.Transform(at, carla.Rotation(yaw=yaw)), attach_to=self.ego)
                        for yaw in CAMERA_YAWS]
        self._images: list[queue.Queue] = []
        for cam in self.cameras:
            q: queue.Queue = queue.Queue()
            cam.listen(q.put)
            self._images.append(q)
        self.collision = world.spawn_actor(library.find("sensor.other.collision"), carla.Transform(),
                                           attach_to=self.ego)
        self._impulses: list[float] = []
        self.collision.listen(lambda e: self._impulses.append(
            math.sqrt(e.normal_impulse.x ** 2 + e.normal_impulse.y ** 2 + e.normal_impulse.z ** 2)))
        self._actors = [*self.cameras, self.collision, self.ego]

    def _pose(self, lane: int, y: float):
        carla = self._carla
        return carla.Transform(carla.Location(x=LANE_X0 + LANE_WIDTH * lane, y=y, z=0.1), carla.Rotation(yaw=-90))

    def reset(self, rng: np.random.RandomState) -> None:
        carla, world = self._carla, self.world
        self.ego.set_transform(self._pose(int(rng.choice(LANES)), SPAWN_Y))
        self.ego.set_target_velocity(carla.Vector3D())
        self.ego.set_target_angular_velocity(carla.Vector3D())
        world.tick()
        self.client.apply_batch_sync([carla.command.DestroyActor(i) for i in self._others])
        world.tick()
        four_wheels = [b for b in world.get_blueprint_library().filter("vehicle.*")
                       if int(b.get_attribute("number_of_wheels")) == 4]
        batch = []
        for _ in range(OTHER_VEHICLES):  # DBC's code sends this batch twice; the second mostly collides
            pose = self._pose(int(rng.choice(LANES)), float(rng.uniform(-OTHER_Y, OTHER_Y)))
            bp = four_wheels[rng.randint(len(four_wheels))]
            if bp.has_attribute("color"):
                colors = bp.get_attribute("color").recommended_values
                bp.set_attribute("color", colors[rng.randint(len(colors))])
            batch.append(carla.command.SpawnActor(bp, pose).then(
                carla.command.SetAutopilot(carla.command.FutureActor, True, self.tm_port)))
        self._others = [r.actor_id for r in self.client.apply_batch_sync(batch, True) if not r.error]
        world.tick()
        self._impulses.clear()
        for q in self._images:  # frames of the old episode
            while not q.empty():
                q.get_nowait()

    def tick(self, steer: float, throttle: float, brake: float) -> tuple[list[np.ndarray], VehicleState]:
        carla = self._carla
        self.ego.apply_control(carla.VehicleControl(throttle=throttle, steer=steer, brake=brake))
        frame = self.world.tick()
        views = [bgra_to_rgb(self._image(q, frame).raw_data, self.size, self.size) for q in self._images]
        state = self._state(sum(self._impulses))
        self._impulses.clear()
        return views, state

    def _image(self, q: queue.Queue, frame: int):
        while True:
            try:
                image = q.get(timeout=TICK_TIMEOUT_S)
            except queue.Empty:
                raise EnvironmentSetupError(f"the CARLA server sent no camera image for frame {frame} within "
                                            f"{TICK_TIMEOUT_S} s: is it overloaded or gone?") from None
            if image.frame == frame:
                return image

    def _state(self, impulse: float) -> VehicleState:
        v, location = self.ego.get_velocity(), self.ego.get_location()
        here = self.map.get_waypoint(location, project_to_road=False)
        highway = None
        if here is not None:
            goal = here.next(GOAL_AHEAD)
            after = goal[0].next(HEADING_AHEAD) if goal else []
            if after:
                a, b = goal[0].transform.location, after[0].transform.location
                norm = math.hypot(b.x - a.x, b.y - a.y) or 1.0
                highway = ((b.x - a.x) / norm, (b.y - a.y) / norm)
        return VehicleState((v.x, v.y, v.z), location.z, here is not None, highway, impulse)

    def close(self) -> None:
        carla = self._carla
        for sensor in self.cameras + [self.collision]:
            sensor.stop()
        self.client.apply_batch_sync([carla.command.DestroyActor(a.id) for a in self._actors]
                                     + [carla.command.DestroyActor(i) for i in self._others])
        settings = self.world.get_settings()
        settings.synchronous_mode, settings.fixed_delta_seconds = False, None
        self.world.apply_settings(settings)
