"""Policy construction from the config, and weight messages: shared by the learner, inference and eval."""

from __future__ import annotations

import hashlib

from optima.config import OptimaConfig
from optima.rl.model import ActorCritic, PolicySpec, weights_to_bytes
from optima.sim import obs as sim_obs
from optima.sim.obs import ObservationLayout
from optima.wire.codec import Sender, messages_pb2


def spec_for(config: OptimaConfig) -> PolicySpec:
    scenario = config.scenario
    return PolicySpec(observation_size=ObservationLayout.of(scenario).size,
                      neighbour_size=scenario.neighbours * len(sim_obs.NEIGHBOUR_FEATURES),
                      global_size=scenario.num_vehicles * len(sim_obs.GLOBAL_FEATURES),
                      hidden=config.learner.hidden, log_std_init=config.learner.log_std_init)


def weights_messages(model: ActorCritic, version: int, sender: Sender):
    blob = weights_to_bytes(model)
    digest = hashlib.sha256(blob).hexdigest()
    return (messages_pb2.WeightsBlob(header=sender.header(), version=version, safetensors=blob, sha256=digest),
            messages_pb2.WeightsAnnouncement(header=sender.header(), version=version, size_bytes=len(blob),
                                             sha256=digest))
