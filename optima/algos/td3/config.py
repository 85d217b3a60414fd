"""TD3's settings: DDPG's, with the defaults of Fujimoto et al. (2018) and CleanRL's td3_continuous_action."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from optima.algos.ddpg.config import DDPGConfig
from optima.configtools import In


@dataclass(frozen=True)
class TD3Config(DDPGConfig):
    """Twin delayed DDPG: DDPG's deterministic actor, exploration noise and Polyak targets, with twin critics
    (the smaller target bootstraps), target-policy smoothing on and the actor and targets delayed."""

    SECTION: ClassVar[str] = "td3"

    critic_lr: In[float, 0, 1, 'open'] = 3e-4
    """Adam learning rate of the twin critics"""
    target_noise: In[float, 0, 10] = 0.2
    """std of the noise on the target actor's action in the critic target (target-policy smoothing)"""
    policy_delay: In[int, 1, 1000] = 2
    """critic steps per actor step; the targets are averaged on the actor's steps only"""
