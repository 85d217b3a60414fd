"""TD3 with parameter sharing: `config` (DDPG's settings, TD3's defaults), `learner` (twin critics, target
smoothing, delayed actor and targets). It serves DDPG's deterministic actor (optima/algos/ddpg/policy.py); its
record and buffer strategy: optima/algos/replay.py."""

from optima.algos.plugin import Algorithm
from optima.algos.td3.config import TD3Config

ALGORITHM = Algorithm(
    name="td3", config=TD3Config, summary="TD3 (replay buffer, twin critics, target smoothing, delayed actor)",
    record="optima.algos.replay", store="optima.algos.replay", policy="optima.algos.ddpg.policy",
    learner="optima.algos.td3.learner", on_policy=False, squashed_actions=True)
