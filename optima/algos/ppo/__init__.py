"""PPO with parameter sharing over the vehicles: `config` (settings), `record` (what the actor records per
step and what a batch carries), `store` (the buffer's on-policy queue: version-gap rule, GAE, central
normalization), `policy` (the actor-critic), `critic` (the buffer's values of the segments it serves) and
`learner` (loss and update), read in that order."""

from optima.algos.plugin import Algorithm
from optima.algos.ppo.config import PPOConfig

ALGORITHM = Algorithm(
    name="ppo", config=PPOConfig, summary="PPO (on-policy queue, GAE in the buffer; constraint: Lagrangian or PID)",
    record="optima.algos.ppo.record", store="optima.algos.ppo.store", policy="optima.algos.ppo.policy",
    learner="optima.algos.ppo.learner", critic="optima.algos.ppo.critic", on_policy=True, squashed_actions=False,
    bf16=True, compiled=True,
    curves={"policy_loss": "policy_loss", "critic_loss": "value_loss", "entropy": "entropy",
            "episode_cost": "episode_cost", "episode_success": "episode_success", "cost_limit": "cost_limit",
            "cost_multiplier": "cost_multiplier", "constraint_start": "constraint_start",
            "episode_travel": "episode_travel", "travel_limit": "travel_limit", "travel_multiplier": "travel_multiplier",
            "approx_kl": "approx_kl", "clip_fraction": "clip_fraction", "log_std": "log_std",
            "explained_variance": "explained_variance", "cost_explained_variance": "cost_explained_variance",
            "travel_explained_variance": "travel_explained_variance",
            "lr": "lr"})
