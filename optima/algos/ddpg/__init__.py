"""DDPG with parameter sharing: `config`, `policy` (the deterministic actor inference serves, with exploration
noise for actors), `learner` (critic target with optional TD3 smoothing, deterministic policy gradient,
Polyak targets). Its record and buffer strategy: optima/algos/replay.py."""

from optima.algos.ddpg.config import DDPGConfig
from optima.algos.plugin import Algorithm

ALGORITHM = Algorithm(
    name="ddpg", config=DDPGConfig, summary="DDPG (replay buffer, deterministic actor, Gaussian exploration)",
    record="optima.algos.replay", store="optima.algos.replay", policy="optima.algos.ddpg.policy",
    learner="optima.algos.ddpg.learner", on_policy=False, squashed_actions=True)
