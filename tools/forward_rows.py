"""The inference forward per active row at a replica's pass sizes (one actor's 8 environments, the default
policy, 200 recorded steps, one thread): fp32 against bf16 autocast entered per pass as a replica does, unpadded
and padded to 64 or 128 rows (nets.BF16_ROWS). Alternates the arms ROUNDS times.
Usage: python tools/forward_rows.py [ROUNDS]"""
import sys, time

import numpy as np
import torch

from optima.algos import make_policy
from optima.config import load_config
from optima.rl import nets
from optima.sim.core import IntersectionVecEnv

torch.set_num_threads(1)
config, cpu = load_config(), torch.device("cpu")
env, policy = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs), make_policy(config).eval()
res, steps = env.reset(seed=0), []
for i in range(200):
    res = env.step(np.random.default_rng(i).uniform(-0.3, 1.0, (*res.active.shape, 2)))
    steps.append((res.observation.copy(), res.neighbours.copy(), res.global_state.copy(), res.active.copy()))
print(f"active rows a pass: mean {np.mean([s[3].sum() for s in steps]):.0f}")
arms = {"fp32": ("fp32", nets.BF16_ROWS), "bf16 unpadded": ("bf16", 1), "bf16 padded 64": ("bf16", 64),
        "bf16 padded 128": ("bf16", 128)}
for _ in range(int(sys.argv[1]) if len(sys.argv) > 1 else 2):
    for name, (precision, rows) in arms.items():
        nets.BF16_ROWS, started, count = rows, time.thread_time(), 0
        for step in steps * 3:
            with torch.no_grad(), nets.matmul_precision(precision, cpu):
                nets.act_on_arrays(policy, *step)
            count += int(step[3].sum())
        print(f"{name:16} {(time.thread_time() - started) / count * 1e6:6.2f} us a row")
