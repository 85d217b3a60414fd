"""SAC with parameter sharing: `config`, `policy` (the squashed Gaussian actor inference serves), `learner`
(twin critics, Polyak targets, automatic temperature). Its record and buffer strategy: optima/algos/replay.py."""

from optima.algos.plugin import Algorithm
from optima.algos.sac.config import SACConfig

ALGORITHM = Algorithm(
    name="sac", config=SACConfig, summary="SAC (replay buffer, twin critics, automatic temperature)",
    record="optima.algos.replay", store="optima.algos.replay", policy="optima.algos.sac.policy",
    learner="optima.algos.sac.learner", on_policy=False, squashed_actions=True,
    curves={"policy_loss": "policy_loss", "critic_loss": "critic_loss", "entropy": "entropy"})
