"""What the critic costs in an inference replica's forward: the default PPO policy's `act` (actor and critic, as a
replica runs it) against the actor alone (the sampled action and its log-probability), per active row, on one
actor's 8 environments over 200 recorded steps, one thread, fp32. Alternates the two ROUNDS times.
Usage: python tools/forward_parts.py [ROUNDS]"""
import sys, time

import numpy as np
import torch

from optima.algos import make_policy
from optima.config import load_config
from optima.rl import nets
from optima.sim.core import IntersectionVecEnv

torch.set_num_threads(1)
config = load_config()
env, policy = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs), make_policy(config).eval()
res, passes = env.reset(seed=0), []
for i in range(200):
    res = env.step(np.random.default_rng(i).uniform(-0.3, 1.0, (*res.active.shape, 2)))
    rows = nets.rows_from_arrays(res.observation, res.neighbours, res.global_state, res.active)
    passes.append(rows.select(rows.active.nonzero().squeeze(-1)))
count = sum(len(rows) for rows in passes)
print(f"active rows a pass: mean {count / len(passes):.0f}")


def actor_only(rows):
    distribution = policy.distribution(rows)
    action = distribution.sample()
    return action, distribution.log_prob(action).sum(-1)


arms = {"act (actor + critic)": policy.act, "actor only": actor_only}
for _ in range(int(sys.argv[1]) if len(sys.argv) > 1 else 2):
    for name, forward in arms.items():
        started = time.thread_time()
        with torch.no_grad():
            for rows in passes * 2:
                forward(rows)
        print(f"{name:22} {(time.thread_time() - started) / (2 * count) * 1e6:6.2f} us a row")
