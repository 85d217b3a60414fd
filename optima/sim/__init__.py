"""The `intersection-40` simulator: batched core, PettingZoo and Gymnasium adapters, highway-env reference.

Usable alone: imports neither the RL code nor the transport.
"""

from optima.sim.core import REWARD_TERMS, IntersectionVecEnv, StepResult


def parallel_env(**overrides):
    """A PettingZoo ParallelEnv of one `intersection-40` environment; keyword arguments override the config."""
    from optima.sim.adapters import IntersectionParallelEnv

    return IntersectionParallelEnv(**overrides)


def vector_env(num_envs: int = 1, **overrides):
    """A Gymnasium VectorEnv with one sub-environment per vehicle slot (shared-policy training)."""
    from optima.sim.adapters import VehicleSlotVectorEnv

    return VehicleSlotVectorEnv(num_envs=num_envs, **overrides)


__all__ = ["IntersectionVecEnv", "StepResult", "REWARD_TERMS", "parallel_env", "vector_env"]
