"""The `intersection-40` simulator: batched core, PettingZoo and Gymnasium adapters, highway-env reference.

Usable alone: imports neither the RL code nor the transport.
"""

import gymnasium

from optima.sim.core import REWARD_TERMS, IntersectionVecEnv, StepResult


def parallel_env(**overrides):
    """A PettingZoo ParallelEnv of one `intersection-40` environment; keyword arguments override the config."""
    from optima.sim.adapters import IntersectionParallelEnv

    return IntersectionParallelEnv(**overrides)


def vector_env(num_envs: int = 1, **overrides):
    """A Gymnasium VectorEnv with one sub-environment per vehicle slot (shared-policy training)."""
    from optima.sim.adapters import VehicleSlotVectorEnv

    return VehicleSlotVectorEnv(num_envs=num_envs, **overrides)


GYMNASIUM_ID = "optima/Intersection40-v0"
if GYMNASIUM_ID not in gymnasium.registry:  # by name: the adapters load only when the env is made
    # make(): one environment, one agent for all vehicles; make_vec(): one sub-environment per vehicle slot
    gymnasium.register(id=GYMNASIUM_ID, entry_point="optima.sim.adapters:IntersectionEnv",
                       vector_entry_point="optima.sim.adapters:VehicleSlotVectorEnv")

__all__ = ["IntersectionVecEnv", "StepResult", "REWARD_TERMS", "GYMNASIUM_ID", "parallel_env", "vector_env"]
