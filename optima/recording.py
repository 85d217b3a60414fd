"""MCAP recordings of evaluation episodes with the protobuf schemas embedded (Foxglove opens them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.writer import Writer
from mcap.reader import make_reader

from optima.sim.core import IntersectionVecEnv, StepResult
from optima.v1 import scene_pb2

TOPIC = "/optima/scene"


class McapRecorder:
    """Records environment 0 of an evaluation: one SceneFrame per step."""

    def __init__(self, path: Path, max_episodes: int = 1):
        self._file = open(path, "wb")
        self._writer = Writer(self._file)
        self.max_episodes, self.episode, self._actions, self._time_ns = max_episodes, 0, None, 0

    def before_step(self, env: IntersectionVecEnv, actions: np.ndarray) -> None:
        self._actions = actions[0]

    def after_step(self, env: IntersectionVecEnv, res: StepResult) -> None:
        if self.episode >= self.max_episodes:
            return
        st, cfg, geo = env.state, env.config, env.geo
        lidar = (res.final_observation if res.env_done[0] else res.observation)[0][:, env.layout.lidar]
        frame = scene_pb2.SceneFrame(
            episode=self.episode, step=int(env.steps[0]) if not res.env_done[0] else 0,
            x=st.x[0], y=st.y[0], heading=st.heading[0], speed=st.speed[0], present=st.present[0],
            halted=st.halted[0], arrived=st.arrived[0], crashed=res.events["crash"][0] > 0, steering=self._actions[:, 0],
            throttle=self._actions[:, 1], lidar=lidar.ravel(), lidar_beams=cfg.lidar_beams, box_half=geo.box_half,
            road_half_width=geo.road_half_width, arm_length=geo.arm_length, corner_radius=cfg.corner_radius,
            lane_width=cfg.lane_width, vehicle_length=cfg.vehicle_length, vehicle_width=cfg.vehicle_width,
            lidar_range=cfg.lidar_range)
        for name, values in res.reward_terms.items():
            frame.reward_terms[name].values.extend(values[0].tolist())
        self._time_ns += int(1e9 / cfg.policy_frequency)
        self._writer.write_message(topic=TOPIC, message=frame, log_time=self._time_ns, publish_time=self._time_ns)
        if res.env_done[0]:
            self.episode += 1

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


def read_frames(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, frame in reader.iter_decoded_messages(topics=[TOPIC]):
            yield frame
