"""TD3's update (Fujimoto et al. 2018): DDPG's learner (optima/algos/ddpg/learner.py, read there top to bottom)
with TD3's three changes on — twin critics whose smaller target bootstraps (clipped double Q), noise on the
target action (smoothing: td3.target_noise > 0 by default), and the actor and both targets stepped every
`policy_delay` critic steps (2 by default). The actor ascends the first critic, as in the paper.
"""

from __future__ import annotations

from optima.algos.ddpg.learner import DDPGLearner


class TD3Learner(DDPGLearner):
    twin_critics = True
    targets_with_actor = True


Learner = TD3Learner
