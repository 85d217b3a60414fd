"""MCAP recordings of evaluation episodes that Foxglove plays.

Three topics, each with its protobuf schema embedded: `/scene` (`foxglove.SceneUpdate`: a cube per vehicle
coloured by state in one entity per driver, the policy's `vehicles`, `human` and `scripted`; the lidar of
vehicle 0 as a line list; the road as line strips in the first update), `/tf` (`foxglove.FrameTransform`,
world -> intersection) for the 3D panel, and `/optima/scene` (our own `optima.v1.SceneFrame` with every
per-vehicle array and who drives each slot, which `optima render --mcap` draws). Timestamps are real: the
recording's start time plus the simulated time.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.writer import Writer

from optima.sim.core import IntersectionVecEnv, StepResult
from optima.sim.drivers import DRIVERS, POLICY
from optima.v1 import scene_pb2

TOPIC = "/optima/scene"
SCENE_TOPIC = "/scene"
TF_TOPIC = "/tf"
FRAME = "intersection"
COLOURS = {"driving": (0.2, 0.45, 0.9), "crashed": (0.9, 0.15, 0.15), "halted": (0.5, 0.5, 0.5),
           "human": (0.8, 0.27, 0.9), "scripted": (0.7, 0.7, 0.7)}


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _colour(rgb, alpha: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _pose(x: float, y: float, z: float = 0.0, heading: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2)))


def road_lines(env: IntersectionVecEnv) -> list[LinePrimitive]:
    """Road edges of the four arms and the kerb arcs, as line strips in the intersection frame."""
    geo, cfg = env.geo, env.config
    half, box, end, r = geo.road_half_width, geo.box_half, geo.box_half + geo.arm_length, cfg.corner_radius
    white = _colour((0.85, 0.85, 0.85))
    lines = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for along_x in (True, False):  # the edge of the arm along x (east/west) or y (north/south)
                a, b = (sx * box, sy * half), (sx * end, sy * half)
                if not along_x:
                    a, b = (sx * half, sy * box), (sx * half, sy * end)
                lines.append(LinePrimitive(type=LinePrimitive.LINE_STRIP, thickness=0.15, color=white,
                                           points=[Point3(x=a[0], y=a[1]), Point3(x=b[0], y=b[1])]))
            centre = (sx * box, sy * box)  # the kerb disc at this box corner
            start = math.atan2(-sy, -sx) - math.pi / 4
            arc = [Point3(x=centre[0] + r * math.cos(start + t), y=centre[1] + r * math.sin(start + t))
                   for t in np.linspace(0.0, math.pi / 2, 12)]
            lines.append(LinePrimitive(type=LinePrimitive.LINE_STRIP, thickness=0.15, color=white, points=arc))
    return lines


class McapRecorder:
    """Records environment 0 of an evaluation: every step on the three topics."""

    def __init__(self, path: Path, max_episodes: int = 1):
        self._file = open(path, "wb")
        self._writer = Writer(self._file)
        self.max_episodes, self.episode, self._actions = max_episodes, 0, None
        self._start_ns, self._step = time.time_ns(), 0

    def before_step(self, env: IntersectionVecEnv, actions: np.ndarray) -> None:
        self._actions = actions[0]

    def after_step(self, env: IntersectionVecEnv, res: StepResult) -> None:
        if self.episode >= self.max_episodes:
            return
        st, cfg, geo = env.state, env.config, env.geo
        self._step += 1
        now = self._start_ns + int(self._step * 1e9 / cfg.policy_frequency)
        crashed = res.events["crash"][0] > 0
        lidar = (res.final_observation if res.env_done[0] else res.observation)[0][:, env.layout.lidar]
        frame = scene_pb2.SceneFrame(
            episode=self.episode, step=int(env.steps[0]) if not res.env_done[0] else 0,
            x=st.x[0], y=st.y[0], heading=st.heading[0], speed=st.speed[0], present=st.present[0],
            halted=st.halted[0], arrived=st.arrived[0], crashed=crashed, steering=self._actions[:, 0],
            throttle=self._actions[:, 1], lidar=lidar.ravel(), lidar_beams=cfg.lidar_beams, box_half=geo.box_half,
            road_half_width=geo.road_half_width, arm_length=geo.arm_length, corner_radius=cfg.corner_radius,
            lane_width=cfg.lane_width, vehicle_length=cfg.vehicle_length, vehicle_width=cfg.vehicle_width,
            lidar_range=cfg.lidar_range, driver=env.drivers[0], class_label=env.groups[0],
            class_names=env.class_names)
        for name, values in res.reward_terms.items():
            frame.reward_terms[name].values.extend(values[0].tolist())
        self._write(TOPIC, frame, now)
        self._write(TF_TOPIC, FrameTransform(timestamp=_stamp(now), parent_frame_id="world", child_frame_id=FRAME,
                                             translation=Vector3(), rotation=Quaternion(w=1.0)), now)
        self._write(SCENE_TOPIC, self._scene(env, crashed, lidar, now), now)
        if res.env_done[0]:
            self.episode += 1

    def _scene(self, env: IntersectionVecEnv, crashed: np.ndarray, lidar: np.ndarray, now: int) -> SceneUpdate:
        st, cfg = env.state, env.config
        # one entity per driver (`vehicles` the policy's, `human`, `scripted`), so that a panel can show or hide
        # each; a human or scripted vehicle that drives has its own colour, a crashed or halted one the state's
        cubes: dict[str, list[CubePrimitive]] = {"vehicles": [], "human": [], "scripted": []}  # sent empty too:
        # an entity left out of an update would keep its last cubes
        for i in np.flatnonzero(st.present[0]):
            code = int(env.drivers[0, i])
            driver = "vehicles" if code == POLICY else DRIVERS[code]
            state = "crashed" if crashed[i] else "halted" if st.halted[0, i] else \
                "driving" if code == POLICY else DRIVERS[code]
            cubes[driver].append(CubePrimitive(
                pose=_pose(st.x[0, i], st.y[0, i], 0.75, st.heading[0, i]),
                size=Vector3(x=cfg.vehicle_length, y=cfg.vehicle_width, z=1.5), color=_colour(COLOURS[state])))
        entities = [SceneEntity(timestamp=_stamp(now), frame_id=FRAME, id=name, cubes=c) for name, c in cubes.items()]
        if st.present[0, 0]:
            angles = st.heading[0, 0] + 2 * np.pi * np.arange(cfg.lidar_beams) / cfg.lidar_beams
            reach = lidar[0] * cfg.lidar_range
            points = []
            for a, d in zip(angles, reach):
                points += [Point3(x=st.x[0, 0], y=st.y[0, 0], z=0.5),
                           Point3(x=st.x[0, 0] + d * math.cos(a), y=st.y[0, 0] + d * math.sin(a), z=0.5)]
            entities.append(SceneEntity(timestamp=_stamp(now), frame_id=FRAME, id="lidar_0", lines=[LinePrimitive(
                type=LinePrimitive.LINE_LIST, thickness=0.05, color=_colour((1.0, 0.8, 0.1), 0.6), points=points)]))
        if self._step == 1:  # the road does not change: one entity that lives for the whole recording
            entities.append(SceneEntity(timestamp=_stamp(now), frame_id=FRAME, id="road", lines=road_lines(env)))
        return SceneUpdate(entities=entities)

    def _write(self, topic: str, message, ns: int) -> None:
        self._writer.write_message(topic=topic, message=message, log_time=ns, publish_time=ns)

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


def read_frames(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, frame in reader.iter_decoded_messages(topics=[TOPIC]):
            yield frame
